#pragma once
// Internal: what registers environments right now, so that the registry
// can say where each id comes from ("posa", "program", or a plugin file).

#include <string>

namespace posa::env::detail {

// Sets the source of the registrations that follow on this thread until
// the scope ends (plugin loading opens one per plugin).
class RegistrationSource {
 public:
  explicit RegistrationSource(std::string source);
  ~RegistrationSource();
  RegistrationSource(const RegistrationSource&) = delete;
  RegistrationSource& operator=(const RegistrationSource&) = delete;

 private:
  std::string previous_;
};

// The current source: "program" outside any scope.
const std::string& registration_source();

}  // namespace posa::env::detail
