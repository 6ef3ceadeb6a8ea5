// posa train under mpirun, end to end: the run directory of a 2-rank run,
// Ctrl-C and resume, a rank that dies, and the subcommands that refuse to
// run under mpirun.

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "../cli_runner.hpp"
#include "../golden.hpp"
#include "posa/analysis/runs.hpp"
#include "posa/io/checkpoint.hpp"

namespace posa {
namespace {

using testing::fresh_dir;
using testing::run_shell;
using testing::shell_quote;

std::string mpirun(int ranks) {
  return std::string(POSA_MPIRUN) + " -np " + std::to_string(ranks) + " " +
         shell_quote(POSA_CLI_PATH);
}

std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// A progress.csv without its timing columns (wall_s, sps).
std::vector<std::string> rows_without_timings(const std::filesystem::path& csv) {
  std::ifstream in(csv);
  std::vector<std::string> out;
  std::string line;
  while (std::getline(in, line)) {
    auto fields = analysis::split_csv_record(line);
    if (fields.size() > 3) fields.erase(fields.begin() + 2, fields.begin() + 4);
    std::string joined;
    for (const auto& f : fields) joined += f + "|";
    out.push_back(joined);
  }
  return out;
}

// The arguments of a run of `iterations` iterations of 1024 steps over
// both ranks, up to its --out directory.
std::string train_args(long iterations) {
  return " train --env Quadratic-m6-k2 --estimator asdg --steps " +
         std::to_string(1024 * iterations) +
         " --steps-per-iteration 1024 --envs 2 --threads 1 --partition-warmup 1 --quiet --out ";
}

// 60 iterations: long enough that a signal sent once a few rows are
// logged arrives well before the run ends, however fast the machine.
const std::string kRun = train_args(60);
constexpr size_t kRows = 61;  // header and 60 iterations

// 240 iterations for the interrupted run: on an idle machine the 60 above
// could all be logged before mpirun passed the signal on to the ranks.
const std::string kLongRun = train_args(240);
constexpr size_t kLongRows = 241;  // header and 240 iterations

TEST(MpiCli, TrainsOnTwoRanksAndCountsTheStepsOfBoth) {
  const auto dir = fresh_dir("mpi-train");
  const auto run = run_shell(mpirun(2) + kRun + shell_quote(dir.string()));
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(slurp(dir / "config.json").find("\"ranks\": 2"), std::string::npos);
  const auto rows = rows_without_timings(dir / "progress.csv");
  ASSERT_EQ(rows.size(), kRows);  // iterations of 1024 steps over both ranks
  EXPECT_EQ(rows.back().rfind("60|61440|", 0), 0u) << rows.back();

  // Its checkpoint resumes only on as many ranks.
  const auto one = testing::run_cli("train --resume " + shell_quote(dir.string()));
  EXPECT_EQ(one.exit_code, 1);
  EXPECT_NE(one.output.find("the checkpoint is of a run on 2 ranks; resume it with mpirun -np 2"),
            std::string::npos)
      << one.output;
  std::filesystem::remove_all(dir);
}

TEST(MpiCli, InterruptedRunResumesToTheSameRun) {
  const auto straight = fresh_dir("mpi-straight"), cut = fresh_dir("mpi-cut");
  ASSERT_EQ(run_shell(mpirun(2) + kLongRun + shell_quote(straight.string())).exit_code, 0);

  // Ctrl-C to mpirun once 4 iterations are logged.
  const std::string csv = (cut / "progress.csv").string();
  const std::string script = mpirun(2) + kLongRun + shell_quote(cut.string()) +
                             " & pid=$!; n=0; while [ $(cat " + shell_quote(csv) +
                             " 2>/dev/null | wc -l) -lt 5 ] && [ $n -lt 4800 ]; do sleep 0.05; "
                             "n=$((n+1)); done; kill -INT $pid; wait $pid";
  const auto interrupted = run_shell("bash -c " + shell_quote(script));
  ASSERT_LT(rows_without_timings(csv).size(), kLongRows) << "the run ended first";
  EXPECT_NE(interrupted.exit_code, 0);
  ASSERT_NE(interrupted.output.find("interrupted: saved iteration"), std::string::npos)
      << interrupted.output;
  const auto resumed =
      run_shell(mpirun(2) + " train --quiet --resume " + shell_quote(cut.string()));
  ASSERT_EQ(resumed.exit_code, 0) << resumed.output;
  // The same seed on the same number of ranks and threads: the same run.
  EXPECT_EQ(rows_without_timings(cut / "progress.csv"),
            rows_without_timings(straight / "progress.csv"));
  std::filesystem::remove_all(straight);
  std::filesystem::remove_all(cut);
}

TEST(MpiCli, ARankThatDiesEndsTheJobAndLeavesAGoodCheckpoint) {
  const auto dir = fresh_dir("mpi-kill");
  const std::string csv = (dir / "progress.csv").string();
  // Once 3 iterations are logged, SIGKILL one of mpirun's child processes
  // (a rank), found through /proc (no procps needed).
  const std::string script =
      mpirun(2) + kRun + shell_quote(dir.string()) + " & pid=$!; n=0; while [ $(cat " +
      shell_quote(csv) +
      " 2>/dev/null | wc -l) -lt 4 ] && [ $n -lt 4800 ]; do sleep 0.05; n=$((n+1)); done; "
      "child=$(awk -v p=$pid '$4 == p {print $1}' /proc/[0-9]*/stat 2>/dev/null | tail -1); "
      "kill -KILL $child; wait $pid";
  const auto killed = run_shell("bash -c " + shell_quote(script));
  ASSERT_LT(rows_without_timings(dir / "progress.csv").size(), kRows) << "the run ended first";
  EXPECT_NE(killed.exit_code, 0);
  EXPECT_NE(killed.output.find("exited on signal 9"), std::string::npos) << killed.output;
  // The checkpoint left behind is whole, and the run continues from it.
  EXPECT_NO_THROW(io::Checkpoint::read(dir / "checkpoint.posa"));
  const auto resumed =
      run_shell(mpirun(2) + " train --quiet --resume " + shell_quote(dir.string()));
  EXPECT_EQ(resumed.exit_code, 0) << resumed.output;
  const auto rows = rows_without_timings(dir / "progress.csv");
  EXPECT_EQ(rows.size(), kRows);
  std::filesystem::remove_all(dir);
}

TEST(MpiCli, OnlyTrainRunsUnderMpirun) {
  const auto run = run_shell(mpirun(2) + " envs");
  EXPECT_NE(run.exit_code, 0);
  EXPECT_NE(run.output.find("posa envs does not run under mpirun; only posa train is distributed"),
            std::string::npos)
      << run.output;
}

// The golden runs of two ranks (data/golden/cases.txt) reproduce their
// progress.csv column by column.
TEST(MpiCli, GoldenRunsReproduceTheirProgressFiles) {
  POSA_REQUIRE_GOLDEN_FILES();
  const auto cases = testing::golden_cases(2);
  ASSERT_FALSE(cases.empty());
  for (const auto& c : cases) {
    const auto dir = fresh_dir("mpi-golden-" + c.name);
    const auto run = run_shell(mpirun(c.ranks) + " train " + c.args + " --quiet --out " +
                               shell_quote(dir.string()));
    ASSERT_EQ(run.exit_code, 0) << run.output;
    const auto golden = testing::golden_dir() / (c.name + ".csv");
    if (testing::golden_write_mode()) {
      std::filesystem::create_directories(golden.parent_path());
      std::filesystem::copy_file(dir / "progress.csv", golden,
                                 std::filesystem::copy_options::overwrite_existing);
    } else {
      EXPECT_EQ(testing::compare_with_golden(dir / "progress.csv", golden), "") << c.name;
    }
    std::filesystem::remove_all(dir);
  }
}

}  // namespace
}  // namespace posa
