// `posa export --run DIR --format c --out policy.h`: the run's policy as a
// dependency-free C99 header (posa/algo/export_c.hpp).

#include <cstdio>
#include <filesystem>

#include "commands.hpp"
#include "posa/algo/export_c.hpp"
#include "posa/algo/saved_policy.hpp"
#include "posa/algo/task.hpp"
#include "posa/core/error.hpp"
#include "posa/io/checkpoint.hpp"

namespace posa::cli {
namespace {

struct ExportOptions {
  std::string run, format = "c", out, name = "posa_policy";
};

int run_export(const ExportOptions& opt) {
  POSA_REQUIRE(opt.format == "c", "export format '" + opt.format + "' is not known; known: c");
  const algo::SavedPolicy saved = algo::read_policy(std::filesystem::path(opt.run));
  const auto task = algo::make_task(saved.spec);  // the action bounds
  const std::string header =
      algo::export_c_header(saved, task->action_low(), task->action_high(), opt.name);
  io::write_file_atomic(opt.out, std::vector<std::uint8_t>(header.begin(), header.end()));
  std::fprintf(stderr, "wrote %s: %s_act() for %s (%ld observations, %ld actions)\n",
               opt.out.c_str(), opt.name.c_str(), saved.spec.env.c_str(),
               static_cast<long>(saved.policy.obs_dim()),
               static_cast<long>(saved.policy.act_dim()));
  return 0;
}

}  // namespace

void register_export(CLI::App& app) {
  auto opt = std::make_shared<ExportOptions>();
  CLI::App* sub =
      app.add_subcommand("export", "Write a saved policy as a dependency-free C header");
  sub->add_option("--run", opt->run, "Run directory (holding checkpoint.posa)")->required();
  sub->add_option("--format", opt->format, "Output format: c (a C99 header)")
      ->capture_default_str();
  sub->add_option("--out", opt->out, "Output file (policy.h)")->required();
  sub->add_option("--name", opt->name, "Prefix of the header's symbols (a C identifier)")
      ->capture_default_str();
  add_command(sub, [opt] { return run_export(*opt); });
}

}  // namespace posa::cli
