// Test plugin: registers Broken-v0 (tests/broken_env.hpp), whose option
// fault=<name> selects the rule it breaks.

#include <memory>

#include "../broken_env.hpp"
#include "posa/env/plugin.hpp"
#include "posa/env/registry.hpp"

POSA_ENV_PLUGIN() {
  posa::env::register_env(
      "Broken-v0", "check-env test task with one deliberate fault",
      [](const posa::env::EnvArgs& args) {
        posa::testing::Fault fault = posa::testing::Fault::kNone;
        for (const auto& [key, value] : args) {
          if (key != "fault") throw posa::Error("Broken-v0 takes only the option fault");
          fault = posa::testing::parse_fault(value);
        }
        return std::make_unique<posa::testing::BrokenEnv>(fault);
      },
      "fault=none|bounds|seed|truncation|flags|nan|state|actions|clipping|partition");
}
