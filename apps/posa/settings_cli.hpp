#pragma once
// The settings of a run specification (posa/algo/spec.hpp) as command-line
// options: one option per setting, its flag, help, type and default taken
// from the setting's declaration.

#include <CLI/CLI.hpp>

#include "posa/algo/spec.hpp"

namespace posa::cli {

// Adds every setting of the table as an option of `sub` that parses into
// `spec` (which must outlive the parse). A bad value is a parse error
// naming the flag and the setting's rule.
void add_run_settings(CLI::App* sub, algo::RunSpec& spec);

}  // namespace posa::cli
