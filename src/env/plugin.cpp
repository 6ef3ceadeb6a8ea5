#include "posa/env/plugin.hpp"

#include <dlfcn.h>

#include <filesystem>
#include <mutex>

#include "posa/core/error.hpp"
#include "registration_source.hpp"

namespace posa::env {
namespace {

using PluginFunction = int (*)(int host_abi);

struct Loaded {
  std::mutex mutex;
  std::vector<std::string> paths;  // canonical
};

Loaded& loaded() {
  static Loaded l;
  return l;
}

// The plugin's entry point; the library stays loaded for the process's
// life (the tasks it registered run its code).
PluginFunction open_plugin(const std::string& path) {
  void* handle = ::dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (handle == nullptr) {
    const char* why = ::dlerror();
    throw Error("env plugin '" + path + "' cannot be loaded: " + (why ? why : "unknown reason"));
  }
  void* symbol = ::dlsym(handle, "posa_env_plugin");
  POSA_REQUIRE(symbol != nullptr, "env plugin '" + path +
                                      "' has no function posa_env_plugin (define it with "
                                      "POSA_ENV_PLUGIN from posa/env/plugin.hpp)");
  return reinterpret_cast<PluginFunction>(symbol);
}

}  // namespace

void load_env_plugin(const std::string& path) {
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  POSA_REQUIRE(std::filesystem::exists(status), "env plugin '" + path + "': no such file");
  POSA_REQUIRE(!std::filesystem::is_directory(status),
               "env plugin '" + path + "' is a directory, not a shared library");
  POSA_REQUIRE(std::filesystem::is_regular_file(status),
               "env plugin '" + path + "' is not a regular file (a shared library is)");
  const std::string canonical = std::filesystem::canonical(path).string();
  Loaded& l = loaded();
  const std::lock_guard lock(l.mutex);
  for (const auto& p : l.paths)
    if (p == canonical) return;
  const PluginFunction entry = open_plugin(canonical);
  int abi = 0;
  try {
    const detail::RegistrationSource source(canonical);
    abi = entry(kEnvPluginAbi);
  } catch (const std::exception& e) {
    throw Error("env plugin '" + path + "': " + e.what());
  }
  POSA_REQUIRE(abi == kEnvPluginAbi, "env plugin '" + path + "' was built for plugin ABI " +
                                         std::to_string(abi) + ", this posa has " +
                                         std::to_string(kEnvPluginAbi) +
                                         ": rebuild it against this posa");
  l.paths.push_back(canonical);
}

void load_env_plugins(const std::vector<std::string>& paths) {
  for (const auto& p : paths) load_env_plugin(p);
}

std::vector<std::string> loaded_env_plugins() {
  Loaded& l = loaded();
  const std::lock_guard lock(l.mutex);
  return l.paths;
}

}  // namespace posa::env
