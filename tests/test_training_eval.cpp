// Evaluation during training (posa/algo/training_eval.hpp): eval.csv rows
// at the interval, best.posa holding the best evaluated policy, a stop at
// a target return, and the errors of settings that cannot go together.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "cli_runner.hpp"
#include "posa/algo/evaluate.hpp"
#include "posa/algo/saved_policy.hpp"
#include "posa/algo/task.hpp"
#include "posa/algo/training_eval.hpp"
#include "posa/analysis/runs.hpp"
#include "posa/io/checkpoint.hpp"
#include "small_spec.hpp"

namespace posa {
namespace {

namespace fs = std::filesystem;
using testing::fresh_dir;
using testing::run_cli;

const std::string kQuadraticSmall =
    "--env Quadratic-m4-k2 --envs 2 --steps-per-iteration 256 --minibatches 4 --epochs 2 --quiet";

std::vector<std::vector<std::string>> csv(const fs::path& path) {
  std::vector<std::vector<std::string>> rows;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) rows.push_back(analysis::split_csv_record(line));
  return rows;
}

TEST(TrainingEval, RowsAtTheIntervalAndTheBestCheckpoint) {
  const fs::path d = fresh_dir("eval-rows");
  const auto r = run_cli("train " + kQuadraticSmall +
                         " --steps 1536 --eval-every 2 --eval-episodes 4 --out " + d.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto rows = csv(d / "eval.csv");
  ASSERT_EQ(rows.size(), 4U);  // header, iterations 2, 4, 6
  EXPECT_EQ(rows[0], algo::eval_columns());
  EXPECT_EQ(rows[1][0], "2");
  EXPECT_EQ(rows[1][1], "512");
  EXPECT_EQ(rows[3][0], "6");
  // best.posa is the checkpoint of the iteration with the best mean.
  std::size_t best = 1;
  for (std::size_t i = 2; i < rows.size(); ++i)
    if (std::stod(rows[i][2]) > std::stod(rows[best][2])) best = i;
  const algo::SavedPolicy saved = algo::read_policy(io::Checkpoint::read(d / "best.posa"));
  EXPECT_EQ(std::to_string(saved.iteration), rows[best][0]);
  // posa eval --best reads it.
  const auto e = run_cli("eval --run " + d.string() + " --best --episodes 2 --json");
  ASSERT_EQ(e.exit_code, 0) << e.output;
  EXPECT_NE(e.output.find("\"iteration\": " + rows[best][0]), std::string::npos) << e.output;
  fs::remove_all(d);
}

TEST(TrainingEval, TheDeterministicMeanIsThatOfItsEpisodes) {
  // A trainer's evaluation equals the episodes replayed one by one from
  // its reset seeds (stream 0xE7A1 of the seed), whatever the pool.
  algo::RunSpec spec = testing::small_spec("Hopper-v4", "ppo", 2, 256);
  spec.eval_every = 1;
  spec.eval_episodes = 3;
  spec.threads = 2;
  algo::Trainer trainer(spec);
  trainer.iterate();
  algo::TrainingEvaluator evaluator(trainer.spec(), algo::task_factory(spec), nullptr, -1);
  const auto e = evaluator.after_iteration(trainer);
  ASSERT_TRUE(e.has_value());
  algo::SavedPolicy snapshot = algo::current_policy(trainer);
  const auto task = algo::make_task(spec);
  Rng seeds(spec.seed, 0xE7A1), unused(0, 0);
  for (int k = 0; k < 3; ++k) {
    const algo::Episode ep = algo::run_episode(snapshot, *task, seeds.next_u64(), true, unused);
    EXPECT_EQ(ep.episode_return, e->returns[static_cast<size_t>(k)]);
    EXPECT_EQ(ep.length, e->lengths[static_cast<size_t>(k)]);
  }
}

TEST(TrainingEval, StopsAtTheTargetReturn) {
  const fs::path d = fresh_dir("eval-stop");
  const auto r = run_cli(
      "train --env Quadratic-m4-k2 --envs 2 --steps-per-iteration 256 "
      "--minibatches 4 --epochs 2 --steps 25600 --eval-every 3 "
      "--eval-episodes 2 --stop-at-return -1e9 --out " +
      d.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("reached the return target -1e+09 at 768 steps"), std::string::npos)
      << r.output;
  EXPECT_EQ(csv(d / "progress.csv").size(), 4U);  // header and 3 iterations
  fs::remove_all(d);
}

TEST(TrainingEval, SettingsThatCannotGoTogether) {
  auto r =
      run_cli("train " + kQuadraticSmall + " --steps 512 --stop-at-return 5 --out /tmp/unused");
  EXPECT_NE(r.output.find("stop_at_return needs evaluations: set eval_every"), std::string::npos)
      << r.output;
  r = run_cli("eval --run " + fresh_dir("no-best").string() + " --best");
  EXPECT_NE(r.output.find("no best.posa there"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace posa
