#pragma once
// Environment ids and construction.
//
// An id may carry task options after a colon, e.g.
// "Quadratic-m6-k2:state=zero,seed=3"; options can also be passed
// separately (the CLI's --env-arg key=value). Unknown ids and unknown
// options are Errors that list what is known.

#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "posa/env/env.hpp"

namespace posa::env {

using EnvArgs = std::map<std::string, std::string>;

struct EnvInfo {
  std::string id;  // canonical id (without options)
  std::string description;
  std::string options;  // documentation of the accepted options, empty if none
};

// The ids posa offers (families such as Quadratic-m<M>-k<K> are listed
// with representative members).
std::vector<EnvInfo> list_envs();

// Builds an environment. `args` adds to (and overrides) options in the id.
std::unique_ptr<Env> make_env(const std::string& id, const EnvArgs& args = {});

// A factory for many identical environments (VecEnv workers).
using EnvFactory = std::function<std::unique_ptr<Env>()>;
EnvFactory env_factory(const std::string& id, const EnvArgs& args = {});

// Parses "key=value" into args (Error if there is no '=').
void parse_env_arg(const std::string& text, EnvArgs& args);

}  // namespace posa::env
