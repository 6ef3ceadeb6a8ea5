#pragma once
// Subcommand registration. Each subcommand lives in its own file and adds
// itself with a register_* function; run_selected runs the one parsed.

#include <CLI/CLI.hpp>
#include <functional>
#include <string>
#include <vector>

#include "posa/algo/spec.hpp"

namespace posa::cli {

using Runner = std::function<int()>;

// Associates `run` with the subcommand `sub`.
void add_command(CLI::App* sub, Runner run);
// Runs the parsed subcommand and returns its exit code.
int run_selected(const CLI::App& app);

// The command line with `--config FILE` replaced by the file's settings:
// each `key = value` line (TOML/INI style; `#` comments and `[section]`
// lines ignored) becomes `--key value`, placed right after the subcommand so
// that flags given on the command line override the file. Errors name the
// file and line.
std::vector<std::string> expand_config_file(int argc, char** argv);

// The key = value settings of such a file, keys as written; every key must
// name a run setting (posa/algo/spec.hpp). Errors name the file and line.
struct FileSetting {
  std::string key, value, where;  // where: "FILE:LINE"
};
std::vector<FileSetting> read_settings_file(const std::string& path);

// Sets every setting of such a file in `spec`; an error names the file and
// line.
void apply_settings_file(algo::RunSpec& spec, const std::string& path);

void register_demo(CLI::App& app);
void register_envs(CLI::App& app);
void register_check_env(CLI::App& app);
void register_bench(CLI::App& app);
void register_train(CLI::App& app);
void register_eval(CLI::App& app);
void register_record(CLI::App& app);
void register_export(CLI::App& app);
void register_variance(CLI::App& app);
void register_compare(CLI::App& app);
void register_plot(CLI::App& app);

}  // namespace posa::cli
