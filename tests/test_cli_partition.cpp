// posa partition --run DIR: the learner's smoothed statistic, written to CSV
// and read back here, gives the report's inside/across ratio when computed
// apart; the partitions match the run's progress.csv and the task's truth;
// runs that learn no partition, or tasks without a truth, are told.

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "cli_runner.hpp"
#include "posa/partition/partition.hpp"
#include "posa/partition/split.hpp"

namespace posa {
namespace {

using testing::fresh_dir;
using testing::run_cli;

const std::string kSmall =
    " --envs 2 --steps-per-iteration 128 --minibatches 4 --epochs 2 --partition-warmup 1 "
    "--partition-patience 1 --overwrite";

std::vector<std::vector<double>> read_csv(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::vector<std::vector<double>> rows;
  for (std::string line; std::getline(in, line);) {
    std::vector<double> row;
    std::stringstream cells(line);
    for (std::string cell; std::getline(cells, cell, ',');) row.push_back(std::stod(cell));
    rows.push_back(row);
  }
  return rows;
}

// The last row's `partition` column of progress.csv.
std::string last_partition(const std::filesystem::path& progress) {
  std::ifstream in(progress);
  std::string header, line, last;
  std::getline(in, header);
  while (std::getline(in, line)) last = line;
  std::vector<std::string> names, cells;
  std::stringstream h(header), c(last);
  for (std::string s; std::getline(h, s, ',');) names.push_back(s);
  for (std::string s; std::getline(c, s, ',');) cells.push_back(s);
  for (std::size_t i = 0; i < names.size(); ++i)
    if (names[i] == "partition") return cells.at(i);
  ADD_FAILURE() << "no partition column";
  return "";
}

TEST(CliPartition, ReportsTheLearnersStatisticAgainstTheTrueBlocks) {
  const auto dir = fresh_dir("partition");
  const auto trained = run_cli("train --env Quadratic-m6-k2 --estimator asdg --steps 1280 --out " +
                               dir.string() + kSmall);
  ASSERT_EQ(trained.exit_code, 0) << trained.output;
  const auto csv = dir / "h.csv";
  const auto r = run_cli("partition --run " + dir.string() + " --json --matrix " + csv.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto j = nlohmann::json::parse(r.output);
  EXPECT_EQ(j["iteration"], 10);
  EXPECT_EQ(j["dims"], 6);
  EXPECT_EQ(j["true_k"], 2);
  EXPECT_EQ(j["current"], last_partition(dir / "progress.csv"));

  // The statistic, read back: symmetric, zero diagonal, not all zero.
  const auto h = read_csv(csv);
  ASSERT_EQ(h.size(), 6u);
  MatrixD w(6, 6);
  for (int i = 0; i < 6; ++i) {
    ASSERT_EQ(h[i].size(), 6u);
    for (int k = 0; k < 6; ++k) w(i, k) = h[i][k];
  }
  EXPECT_LT((w - w.transpose()).cwiseAbs().maxCoeff(), 1e-6 * w.cwiseAbs().maxCoeff());
  EXPECT_EQ(w.diagonal().cwiseAbs().maxCoeff(), 0.0);
  EXPECT_GT(w.maxCoeff(), 0.0);

  // The ratio and the ARIs, computed here from the file and the partitions.
  const Partition truth = Partition::parse(6, j["true"].get<std::string>());
  double inside = 0, across = 0;
  int n_inside = 0, n_across = 0;
  for (int a = 0; a < 6; ++a)
    for (int b = a + 1; b < 6; ++b) {
      if (truth.same_block(a, b)) {
        inside += w(a, b);
        ++n_inside;
      } else {
        across += w(a, b);
        ++n_across;
      }
    }
  EXPECT_NEAR(j["inside_over_across"].get<double>(), (inside / n_inside) / (across / n_across),
              1e-6);
  const Partition current = Partition::parse(6, j["current"].get<std::string>());
  EXPECT_NEAR(j["ari_current"].get<double>(), partition::adjusted_rand_index(current, truth),
              1e-12);
  EXPECT_NEAR(j["ari_at_true_k"].get<double>(),
              partition::adjusted_rand_index(
                  partition::split(w, 2, partition::SplitMethod::kAverageLinkage), truth),
              1e-12);

  const auto text = run_cli("partition --run " + dir.string());
  ASSERT_EQ(text.exit_code, 0) << text.output;
  EXPECT_NE(text.output.find("against the task's 2 true blocks"), std::string::npos) << text.output;
}

TEST(CliPartition, ARunWithoutALearnedPartitionOrATaskWithoutTruthIsTold) {
  const auto dir = fresh_dir("partition-ppo");
  ASSERT_EQ(run_cli("train --env Quadratic-m6-k2 --estimator ppo --steps 256 --out " +
                    dir.string() + kSmall)
                .exit_code,
            0);
  const auto r = run_cli("partition --run " + dir.string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("the run (estimator ppo) learns no partition"), std::string::npos)
      << r.output;

  const auto hopper = fresh_dir("partition-hopper");
  const auto trained = run_cli("train --env Hopper-v4 --estimator asdg --steps 256 --out " +
                               hopper.string() + kSmall);
  ASSERT_EQ(trained.exit_code, 0) << trained.output;
  const auto h = run_cli("partition --run " + hopper.string());
  ASSERT_EQ(h.exit_code, 0) << h.output;
  EXPECT_NE(h.output.find("the task has no known partition"), std::string::npos) << h.output;
  const auto j =
      nlohmann::json::parse(run_cli("partition --run " + hopper.string() + " --json").output);
  EXPECT_TRUE(j["true"].is_null());
  EXPECT_TRUE(j["ari_current"].is_null());
}

}  // namespace
}  // namespace posa
