#pragma once
// Names of parameterised test cases built from an environment id and an
// estimator preset (GoogleTest allows only letters, digits and '_').

#include <cctype>
#include <string>

namespace posa::testing {

// "<env>_<estimator>" with every other character replaced by '_'.
inline std::string env_estimator_name(const std::string& env, const std::string& estimator) {
  std::string name = env + "_" + estimator;
  for (char& ch : name)
    if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
  return name;
}

}  // namespace posa::testing
