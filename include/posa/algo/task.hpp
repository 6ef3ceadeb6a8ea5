#pragma once
// The task of a run specification: its environment plugins loaded
// (env_plugin), its options (env_arg) parsed, its id (env) made. Every
// path that makes a run's task goes through here (training, resume,
// eval, compare), so that a run recorded with a plugin finds it again.

#include <memory>
#include <string>
#include <vector>

#include "posa/algo/spec.hpp"
#include "posa/env/registry.hpp"

namespace posa::algo {

// env_arg as options (an Error for an item without '=').
env::EnvArgs task_options(const RunSpec& spec);
// Loads spec.env_plugin, then a factory of spec.env with its options
// (an Error, before any worker starts, for an unknown id or option).
env::EnvFactory task_factory(const RunSpec& spec);
std::unique_ptr<env::Env> make_task(const RunSpec& spec);

// Plugin paths made absolute, so that a recorded run loads the same files
// from any working directory.
std::vector<std::string> absolute_paths(const std::vector<std::string>& paths);
// Task options (key=value) with the value of every key ending in "_file"
// (xml_file) made absolute where it names a file relative to the working
// directory, for the same reason.
std::vector<std::string> absolute_file_options(const std::vector<std::string>& items);

}  // namespace posa::algo
