// Test plugin: built for another plugin ABI version; it must be refused
// before it registers anything.

#include "posa/env/plugin.hpp"

extern "C" __attribute__((visibility("default"))) int posa_env_plugin(int) {
  return posa::env::kEnvPluginAbi + 1;
}
