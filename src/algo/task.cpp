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

std::vector<std::string> absolute_file_options(const std::vector<std::string>& items) {
  std::vector<std::string> out;
  for (const auto& item : items) {
    const auto eq = item.find('=');
    const std::string key = item.substr(0, eq);
    const bool is_file =
        eq != std::string::npos && key.size() > 5 && key.compare(key.size() - 5, 5, "_file") == 0;
    std::error_code ec;
    const std::filesystem::path value = is_file ? item.substr(eq + 1) : "";
    if (is_file && value.is_relative() && std::filesystem::is_regular_file(value, ec)) {
      out.push_back(key + "=" + std::filesystem::absolute(value).lexically_normal().string());
    } else {
      out.push_back(item);
    }
  }
  return out;
}

}  // namespace posa::algo
