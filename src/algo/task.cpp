#include "posa/algo/task.hpp"

#include <filesystem>

#include "posa/env/plugin.hpp"

namespace posa::algo {

env::EnvArgs task_options(const RunSpec& spec) {
  env::EnvArgs args;
  for (const auto& item : spec.env_arg) env::parse_env_arg(item, args);
  return args;
}

env::EnvFactory task_factory(const RunSpec& spec) {
  env::load_env_plugins(spec.env_plugin);
  return env::env_factory(spec.env, task_options(spec));
}

std::unique_ptr<env::Env> make_task(const RunSpec& spec) {
  env::load_env_plugins(spec.env_plugin);
  return env::make_env(spec.env, task_options(spec));
}

std::vector<std::string> absolute_paths(const std::vector<std::string>& paths) {
  std::vector<std::string> out;
  for (const auto& p : paths)
    out.push_back(std::filesystem::absolute(p).lexically_normal().string());
  return out;
}

}  // namespace posa::algo
