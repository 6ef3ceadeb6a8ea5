// Test plugin: registers an id posa already has (Hopper-v4), which the
// registry must refuse.

#include <memory>

#include "../broken_env.hpp"
#include "posa/env/plugin.hpp"
#include "posa/env/registry.hpp"

POSA_ENV_PLUGIN() {
  posa::env::register_env("Hopper-v4", "a second Hopper-v4", [](const posa::env::EnvArgs&) {
    return std::make_unique<posa::testing::BrokenEnv>(posa::testing::Fault::kNone);
  });
}
