// Compiled into every program that links posa::posa from an installed
// package (posaConfig.cmake adds it to the target's sources, with
// POSA_PACKAGE_MODEL_DIR the package's own share/posa/models): the
// library, a static archive, cannot know the prefix it was installed to,
// so the program tells it before main runs.
#include "posa/env/mujoco/mujoco_env.hpp"

namespace {

[[maybe_unused]] const bool posa_package_models = [] {
  posa::env::set_package_model_dir(POSA_PACKAGE_MODEL_DIR);
  return true;
}();

}  // namespace
