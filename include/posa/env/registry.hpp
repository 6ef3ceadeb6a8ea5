#pragma once
// Environment ids and construction: one registry, which posa's own tasks
// and a user's (register_env) join alike, used by the library and the
// command line.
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
  std::string source;   // "posa", "program" (register_env), or the plugin file that registered it
};

using EnvMaker = std::function<std::unique_ptr<Env>(const std::string& id, const EnvArgs& args)>;

// A family of ids made by one function: a single id, or many that share a
// pattern (Quadratic-m<M>-k<K>).
struct EnvFamily {
  std::string name;  // the single id, or the pattern as shown ("Quadratic-m<M>-k<K>")
  std::string description;
  std::string options;               // documentation of the accepted options, empty if none
  std::vector<std::string> members;  // ids listed by list_envs(); a single id lists itself
  // Whether `id` (without options) is the family's; null: id == name.
  std::function<bool(const std::string& id)> matches;
  EnvMaker make;  // an Error for options it does not take
};

// Adds a family to the registry. An Error when its name, or one of its
// listed members, is an id the registry already makes.
void register_env(EnvFamily family);
// One id whose environment takes no options beyond those `make` reads.
void register_env(const std::string& id, const std::string& description,
                  std::function<std::unique_ptr<Env>(const EnvArgs& args)> make,
                  const std::string& options = "");
// The description and options of the family that makes `id` (an Error
// for an unknown id, listing the known ones).
EnvInfo describe_env(const std::string& id);
// Whether the registry makes `id` (options after ':' ignored).
bool is_registered(const std::string& id);

// The ids of every family (families such as Quadratic-m<M>-k<K> listed
// with representative members), posa's own first.
std::vector<EnvInfo> list_envs();

// Builds an environment. `args` adds to (and overrides) options in the id.
std::unique_ptr<Env> make_env(const std::string& id, const EnvArgs& args = {});

// A factory for many identical environments (VecEnv workers).
using EnvFactory = std::function<std::unique_ptr<Env>()>;
EnvFactory env_factory(const std::string& id, const EnvArgs& args = {});

// Parses "key=value" into args (Error if there is no '=').
void parse_env_arg(const std::string& text, EnvArgs& args);

}  // namespace posa::env
