// The reacher as a plugin: posa train --env-plugin libreacher_plugin.so
// --env TwoLinkReacher-v0.

#include <posa/env/plugin.hpp>

#include "reacher.hpp"

POSA_ENV_PLUGIN() {
  reacher::register_reacher();
}
