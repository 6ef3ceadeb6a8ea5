#pragma once
// Environment plugins: shared libraries that add tasks to the registry
// (posa/env/registry.hpp) when they are loaded, so that `posa train
// --env-plugin libmytask.so --env MyTask-v0` trains a task posa was not
// built with.
//
// A plugin defines one C function through POSA_ENV_PLUGIN, whose body
// registers its tasks:
//
//   #include <posa/env/plugin.hpp>
//   POSA_ENV_PLUGIN() {
//     posa::env::register_env("CartPole-v0", "cart-pole swing-up",
//                             [](const posa::env::EnvArgs&) { return std::make_unique<CartPole>();
//                             });
//   }
//
// A plugin does not link posa's library: it is built against posa's
// headers (CMake: posa_add_env_plugin, or target posa::plugin) and its
// references to posa resolve to the program that loads it, which holds
// the one registry. That program must export its symbols: the posa
// executable does, and so does any program built with posa's CMake
// function posa_enable_env_plugins().
//
// The host passes its plugin ABI version; a plugin built for another
// version registers nothing and is refused with a message that says to
// rebuild it. The version changes whenever Env, the registry or the types
// they use change their layout.

#include <string>
#include <vector>

namespace posa::env {

// 2: Env::render_views. 3: Env::observation_blocks.
inline constexpr int kEnvPluginAbi = 3;

// Loads the plugin at `path` and runs its registration, once per file and
// process (a second load of the same file does nothing). One-line Errors
// for: no such file; not a loadable library (with the loader's message,
// e.g. an undefined symbol); no posa_env_plugin function; another ABI
// version; and whatever its registration throws (an id registered twice).
void load_env_plugin(const std::string& path);
void load_env_plugins(const std::vector<std::string>& paths);

// The plugins loaded so far, as canonical paths, in load order.
std::vector<std::string> loaded_env_plugins();

}  // namespace posa::env

// The exported function, whose body follows the macro. Returns the ABI
// version the plugin was built for, and registers only when the host's
// is the same.
#define POSA_ENV_PLUGIN()                                                               \
  static void posa_env_plugin_register_();                                              \
  extern "C" __attribute__((visibility("default"))) int posa_env_plugin(int host_abi) { \
    if (host_abi == ::posa::env::kEnvPluginAbi) posa_env_plugin_register_();            \
    return ::posa::env::kEnvPluginAbi;                                                  \
  }                                                                                     \
  static void posa_env_plugin_register_()
