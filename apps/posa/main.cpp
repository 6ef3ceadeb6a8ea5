// posa command line: one file per subcommand, registered here.

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdio>
#include <exception>

#include "commands.hpp"
#include "posa/core/error.hpp"
#include "posa/dist/communicator.hpp"
#include "posa/version.hpp"

int main(int argc, char** argv) {
  CLI::App app{"posa: policy optimisation with second-order advantage information"};
  app.set_version_flag("--version", std::string("posa ") + posa::kVersion);
  app.require_subcommand(1);
  posa::cli::register_demo(app);
  posa::cli::register_envs(app);
  posa::cli::register_check_env(app);
  posa::cli::register_train(app);
  posa::cli::register_eval(app);
  posa::cli::register_partition(app);
  posa::cli::register_record(app);
  posa::cli::register_export(app);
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
    // Only training is distributed: N copies of another subcommand would
    // do the same work N times into the same files.
    if (posa::dist::launched_by_mpi() && app.get_subcommands().front()->get_name() != "train")
      throw posa::Error("posa " + app.get_subcommands().front()->get_name() +
                        " does not run under mpirun; only posa train is distributed");
    return posa::cli::run_selected(app);
  } catch (const std::exception& e) {
    if (posa::dist::distributed()) {
      // One rank's error must end the whole job: the others would wait in
      // their next collective forever.
      std::fprintf(stderr, "posa: error on rank %d: %s\n", posa::dist::world().rank(), e.what());
      posa::dist::abort_job(1);
    }
    std::fprintf(stderr, "posa: error: %s\n", e.what());
    return 1;
  }
}
