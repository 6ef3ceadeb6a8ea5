// `posa partition --run DIR`: what the run's partition learner holds (its
// smoothed Hessian statistic, the partition in use and the one it is
// moving to) against the task's true partition when the task knows it.

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "posa/algo/partition_report.hpp"
#include "posa/algo/run_dir.hpp"
#include "posa/core/error.hpp"
#include "posa/dist/communicator.hpp"

namespace posa::cli {
namespace {

struct PartitionOptions {
  std::string run;
  std::string matrix;  // CSV file for Hbar
  bool json = false;
};

// NaN as JSON null.
nlohmann::json number(double v) {
  return std::isnan(v) ? nlohmann::json() : nlohmann::json(v);
}

void write_matrix(const std::filesystem::path& path, const MatrixD& w) {
  std::ofstream out(path);
  POSA_REQUIRE(out.good(), "cannot write " + path.string());
  char cell[32];
  for (Index i = 0; i < w.rows(); ++i) {
    for (Index j = 0; j < w.cols(); ++j) {
      std::snprintf(cell, sizeof cell, "%.9g", w(i, j));
      out << (j ? "," : "") << cell;
    }
    out << '\n';
  }
  out.close();
  POSA_REQUIRE(out.good(), "cannot write " + path.string());
}

int run_partition(const PartitionOptions& opt) {
  const auto trainer = algo::resume_trainer(opt.run, dist::world());
  const algo::PartitionReport r = algo::partition_report(*trainer);
  if (!opt.matrix.empty()) write_matrix(opt.matrix, r.smoothed);
  const auto k = [](const std::optional<Partition>& p) {
    return p ? nlohmann::json(p->num_blocks()) : nlohmann::json();
  };
  if (opt.json) {
    nlohmann::json j{{"run", opt.run},
                     {"iteration", r.iteration},
                     {"dims", r.smoothed.rows()},
                     {"current", r.current.to_string()},
                     {"current_k", r.current.num_blocks()},
                     {"candidate", r.candidate.to_string()},
                     {"candidate_k", r.candidate.num_blocks()},
                     {"true", r.truth ? nlohmann::json(r.truth->to_string()) : nlohmann::json()},
                     {"true_k", k(r.truth)},
                     {"inside_over_across", number(r.inside_over_across)},
                     {"ari_current", number(r.ari_current)},
                     {"ari_candidate", number(r.ari_candidate)},
                     {"ari_at_true_k", number(r.ari_at_true_k)}};
    std::printf("%s\n", j.dump(2).c_str());
    return 0;
  }
  std::printf(
      "iteration %ld, %ld dims: the partition in use has %d blocks, the split it moves to "
      "%d\n",
      r.iteration, static_cast<long>(r.smoothed.rows()), r.current.num_blocks(),
      r.candidate.num_blocks());
  if (!r.truth) {
    std::printf("the task has no known partition to compare with\n");
    return 0;
  }
  std::printf(
      "against the task's %d true blocks: ARI %.3f in use, %.3f of the split it moves to, "
      "%.3f of the statistic split at the true K; the statistic's mean weight inside the "
      "true blocks is %.3f times its mean across them\n",
      r.truth->num_blocks(), r.ari_current, r.ari_candidate, r.ari_at_true_k, r.inside_over_across);
  return 0;
}

}  // namespace

void register_partition(CLI::App& app) {
  auto opt = std::make_shared<PartitionOptions>();
  CLI::App* sub = app.add_subcommand(
      "partition", "What a run's partition learner holds, against the task's true partition");
  sub->add_option("--run", opt->run, "Run directory (holding checkpoint.posa)")->required();
  sub->add_option("--matrix", opt->matrix,
                  "Write the smoothed Hessian statistic (m x m) to this CSV file");
  sub->add_flag("--json", opt->json, "Print JSON");
  add_command(sub, [opt] { return run_partition(*opt); });
}

}  // namespace posa::cli
