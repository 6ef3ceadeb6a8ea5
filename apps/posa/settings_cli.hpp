#pragma once
// The settings of a run specification (posa/algo/spec.hpp) as command-line
// options: one option per setting, its flag, help, type and default taken
// from the setting's declaration.

#include <CLI/CLI.hpp>
#include <functional>
#include <set>
#include <string>

#include "posa/algo/spec.hpp"

namespace posa::cli {

// Adds every setting of the table as an option of `sub` that parses into
// `spec` (which must outlive the parse). A bad value is a parse error
// naming the flag and the setting's rule. `given`, when not null, gets
// the name of every setting the command line (or its --config) sets.
void add_run_settings(CLI::App* sub, algo::RunSpec& spec, std::set<std::string>* given = nullptr);

// A one-line warning ("" when there is none) for more threads than help:
// more than `cores`, or than the environments the threads step. Both
// make training slower, not faster (docs/RESULTS.md, "Reliability").
std::string threads_warning(const algo::RunSpec& spec, unsigned cores);

}  // namespace posa::cli
