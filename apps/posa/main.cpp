// posa command line: one file per subcommand, registered here.

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdio>
#include <exception>

#include "commands.hpp"
#include "posa/version.hpp"

int main(int argc, char** argv) {
  CLI::App app{"posa: policy optimisation with second-order advantage information"};
  app.set_version_flag("--version", std::string("posa ") + posa::kVersion);
  app.require_subcommand(1);
  posa::cli::register_demo(app);
  posa::cli::register_envs(app);
  posa::cli::register_train(app);
  posa::cli::register_eval(app);
  posa::cli::register_variance(app);
  posa::cli::register_bench(app);
  posa::cli::register_compare(app);
  posa::cli::register_plot(app);
  std::vector<std::string> args;
  try {
    args = posa::cli::expand_config_file(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "posa: error: %s\n", e.what());
    return 2;
  }
  std::reverse(args.begin(), args.end());  // CLI11 takes the arguments last-first
  try {
    app.parse(args);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    return posa::cli::run_selected(app);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "posa: error: %s\n", e.what());
    return 1;
  }
}
