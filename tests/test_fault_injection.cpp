// Fault injection on run directories, through the posa binary: concurrent
// writers, kill -9 of train and of compare at random points followed by a
// rerun, truncated and edited logs, resumes with conflicting settings, a
// full disk at each write (POSA_FAIL_WRITE, io/checkpoint.hpp), Ctrl-C
// twice, more threads than help and inputs that cannot be honoured. Each
// case asserts that nothing is lost (the rerun ends with the rows of an
// undisturbed run) or that the error names the problem and changes no
// file. Small quadratic runs, so that the whole suite stays fast under the
// sanitizers too.

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <future>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <thread>

#include "cli_runner.hpp"
#include "posa/algo/run_dir.hpp"
#include "posa/algo/saved_policy.hpp"
#include "posa/core/error.hpp"
#include "posa/io/dir_lock.hpp"
#include "posa/io/progress_log.hpp"

namespace posa {
namespace {

namespace fs = std::filesystem;
using testing::fresh_dir;
using testing::run_cli;
using testing::run_shell;
using testing::shell_quote;

// Four iterations of 256 steps, an evaluation every second one: every
// file of a run directory is written (config, both logs, a checkpoint
// after every iteration and best.posa).
const std::string kRun =
    "train --env Quadratic-m4-k2 --envs 2 --threads 1 --steps-per-iteration 256 --minibatches 4 "
    "--epochs 2 --seed 7 --eval-every 2 --eval-episodes 2 --checkpoint-seconds 0 --quiet "
    "--steps 1024";
// Long enough (40 iterations) to be killed part way, after any checkpoint.
const std::string kLong =
    "train --env Quadratic-m4-k2 --envs 2 --threads 1 --steps-per-iteration 256 --minibatches 4 "
    "--epochs 8 --seed 7 --checkpoint-seconds 0 --quiet --steps 10240";

// Under the sanitizers (about 5x slower per process) the disk-full loop
// fails every other write and the kill loop runs 3 times, not 6: the
// release build's run covers every write and point, and the sanitizers
// see each kind of write and of recovery. (Measured under ASan on 2
// cores: 52 s and 42 s with every repeat, the suite's two slowest.)
#ifdef POSA_TESTS_SANITIZED
constexpr int kWriteStride = 2;
constexpr int kKills = 3;
#else
constexpr int kWriteStride = 1;
constexpr int kKills = 6;
#endif

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// A log's rows without the timing columns (wall_s, sps) of progress.csv.
std::vector<std::string> rows_of(const fs::path& p, bool timing_columns = true) {
  std::ifstream in(p);
  std::vector<std::string> rows;
  for (std::string line; std::getline(in, line);) {
    std::stringstream cells(line);
    std::string cell, row;
    for (int i = 0; std::getline(cells, cell, ','); ++i)
      if (!timing_columns || (i != 2 && i != 3)) row += cell + ",";
    rows.push_back(row);
  }
  return rows;
}

// The directory of an undisturbed run of `args`, made once per process.
const fs::path& clean_run(const std::string& args) {
  static std::map<std::string, fs::path> made;
  auto it = made.find(args);
  if (it != made.end()) return it->second;
  const fs::path d = fresh_dir("clean-" + std::to_string(made.size()));
  const auto r = run_cli(args + " --out " + d.string());
  EXPECT_EQ(r.exit_code, 0) << r.output;
  return made.emplace(args, d).first->second;
}

// The rerun after a fault: a resume when a checkpoint survived, else the
// run again (--overwrite: its logs are there, but no checkpoint).
testing::CliResult rerun(const std::string& args, const fs::path& d) {
  if (fs::exists(d / "checkpoint.posa")) return run_cli("train --resume " + d.string());
  return run_cli(args + " --overwrite --out " + d.string());
}

// Nothing lost: the run in `d` holds the rows of the undisturbed one.
void expect_same_run(const fs::path& d, const fs::path& clean, const std::string& what) {
  EXPECT_EQ(rows_of(d / "progress.csv"), rows_of(clean / "progress.csv")) << what;
  if (fs::exists(clean / "eval.csv")) {
    EXPECT_EQ(rows_of(d / "eval.csv", false), rows_of(clean / "eval.csv", false)) << what;
    EXPECT_EQ(algo::read_best_policy(d).iteration, algo::read_best_policy(clean).iteration) << what;
  }
  EXPECT_EQ(algo::read_policy(d).iteration, algo::read_policy(clean).iteration) << what;
}

TEST(FaultInjection, DiskFullAtEachWriteLosesNothing) {
  const fs::path& clean = clean_run(kRun);
  int writes = 0;
  for (int n = 1; n <= 40; n += kWriteStride) {
    const fs::path d = fresh_dir("full-" + std::to_string(n));
    const auto cut = run_cli(kRun + " --out " + d.string(), "POSA_FAIL_WRITE=" + std::to_string(n));
    if (cut.exit_code == 0) break;  // fewer than n writes: every one was failed once
    writes = n;
    EXPECT_EQ(cut.exit_code, 1) << cut.output;
    EXPECT_NE(cut.output.find("posa: error: cannot write " + d.string() + "/"), std::string::npos)
        << "write " << n << ": " << cut.output;
    EXPECT_NE(cut.output.find("No space left on device"), std::string::npos) << cut.output;
    const auto again = rerun(kRun, d);
    ASSERT_EQ(again.exit_code, 0) << "after write " << n << " failed: " << again.output;
    expect_same_run(d, clean, "write " + std::to_string(n) + " failed");
    fs::remove_all(d);
  }
  // config.json, the logs' headers, five checkpoints, four rows, two
  // evaluations and best.posa at least.
  EXPECT_GE(writes, 15 - kWriteStride + 1);
}

TEST(FaultInjection, KillDashNineOfTrainAtRandomPointsThenRerun) {
  const fs::path& clean = clean_run(kLong);
  std::mt19937 random(2026);
  for (int k = 0; k < kKills; ++k) {
    const fs::path d = fresh_dir("kill-" + std::to_string(k));
    // Killed once its log has 1 to 30 rows (of 40), however slow the machine.
    const int rows = std::uniform_int_distribution<int>(2, 31)(random);
    const std::string script = shell_quote(POSA_CLI_PATH) + " " + kLong + " --out " + d.string() +
                               " & pid=$!; n=0; while [ $(cat " +
                               shell_quote((d / "progress.csv").string()) +
                               " 2>/dev/null | wc -l) -lt " + std::to_string(rows) +
                               " ] && [ $n -lt 1200 ]; do sleep 0.01; n=$((n+1)); done; "
                               "kill -9 $pid; wait $pid";
    run_shell("bash -c " + shell_quote(script));
    const auto again = rerun(kLong, d);
    ASSERT_EQ(again.exit_code, 0) << "killed after " << rows << " rows: " << again.output;
    expect_same_run(d, clean, "killed after " + std::to_string(rows - 1) + " rows");
    fs::remove_all(d);
  }
}

// kill -9 of compare: its runs get SIGTERM (a parent-death signal) and
// save; an immediate rerun waits for them and completes every run.
TEST(FaultInjection, KillDashNineOfCompareThenRerun) {
  const fs::path d = fresh_dir("compare-kill");
  fs::create_directories(d);
  std::ofstream(d / "run.toml") << "envs = 2\nsteps-per-iteration = 256\nminibatches = 4\n"
                                   "epochs = 8\n";
  const std::string args =
      "compare --env Quadratic-m4-k2 --estimators ppo --seeds 1,2 --steps "
      "10240 --jobs 2 --train-config " +
      (d / "run.toml").string() + " --out " + (d / "cmp").string();
  const fs::path seed1 = d / "cmp" / "ppo" / "seed1";
  const std::string script = shell_quote(POSA_CLI_PATH) + " " + args +
                             " & pid=$!; n=0; while [ $(cat " +
                             shell_quote((seed1 / "progress.csv").string()) +
                             " 2>/dev/null | wc -l) -lt 4 ] && [ $n -lt 1200 ]; do sleep 0.01; "
                             "n=$((n+1)); done; kill -9 $pid; wait $pid";
  run_shell("bash -c " + shell_quote(script));
  const auto again = run_cli(args);
  ASSERT_EQ(again.exit_code, 0) << again.output;
  // The orphaned run was told to stop, and did, before the rerun took it on.
  EXPECT_NE(read_text(seed1 / "train.log").find("posa: stopping after this iteration"),
            std::string::npos)
      << read_text(seed1 / "train.log");
  for (const char* seed : {"seed1", "seed2"}) {
    const fs::path run = d / "cmp" / "ppo" / seed;
    EXPECT_EQ(rows_of(run / "progress.csv").size(), 41u) << seed;
    EXPECT_NO_THROW(io::resumable_rows(run / "progress.csv", algo::progress_columns(), 40));
    EXPECT_EQ(io::DirectoryLock::holder(run), "") << seed;
  }
  EXPECT_TRUE(fs::exists(d / "cmp" / "summary.json"));
  fs::remove_all(d);
}

TEST(FaultInjection, ConcurrentWritersOneWinsTheOtherIsTold) {
  const fs::path d = fresh_dir("concurrent");
  const std::string train = kLong + " --out " + d.string();
  auto first = std::async(std::launch::async, [&] { return run_cli(train); });
  auto second = std::async(std::launch::async, [&] { return run_cli(train); });
  const auto a = first.get(), b = second.get();
  const auto& loser = a.exit_code == 0 ? b : a;
  EXPECT_EQ(std::min(a.exit_code, b.exit_code), 0) << a.output << b.output;
  EXPECT_EQ(loser.exit_code, 1) << loser.output;
  EXPECT_NE(loser.output.find("is being written by process"), std::string::npos) << loser.output;
  expect_same_run(d, clean_run(kLong), "the winner's run");

  // Two compares into one directory: the second is refused at once.
  const std::string cmp =
      "compare --env Quadratic-m4-k2 --estimators ppo --seeds 1 --steps 20480 "
      "--out " +
      (d / "cmp").string();
  auto c1 = std::async(std::launch::async, [&] { return run_cli(cmp); });
  auto c2 = std::async(std::launch::async, [&] { return run_cli(cmp); });
  const auto x = c1.get(), y = c2.get();
  EXPECT_EQ(std::min(x.exit_code, y.exit_code), 0) << x.output << y.output;
  const auto& refused = x.exit_code == 0 ? y : x;
  EXPECT_NE(refused.output.find(d.string() + "/cmp is being written by process"), std::string::npos)
      << refused.output;
  fs::remove_all(d);
}

// A log that lost or garbled a row the checkpoint covers stops the resume
// with the file and the first bad row, and no file is changed.
TEST(FaultInjection, TruncatedAndEditedLogsStopTheResume) {
  const fs::path& clean = clean_run(kRun);
  const std::string text = read_text(clean / "progress.csv");
  std::vector<std::size_t> ends;  // the offset of each line's end
  for (std::size_t i = text.find('\n'); i != std::string::npos; i = text.find('\n', i + 1))
    ends.push_back(i);
  ASSERT_EQ(ends.size(), 5u);
  const auto line = [&](int i) {  // line i (0: the header), with its line end
    const std::size_t b = i == 0 ? 0 : ends[static_cast<std::size_t>(i) - 1] + 1;
    return text.substr(b, ends[static_cast<std::size_t>(i)] + 1 - b);
  };
  struct Case {
    std::string name, file, content, needle;
  };
  const std::string eval = read_text(clean / "eval.csv");
  const std::vector<Case> cases = {
      {"cut", "progress.csv", text.substr(0, ends[2] - 10),
       "progress.csv: line 3 is cut short (19 of 20 fields, no line end)"},
      {"missing-row", "progress.csv", line(0) + line(1) + line(3) + line(4),
       "progress.csv: line 3 is iteration 3 where iteration 2 belongs"},
      {"swapped", "progress.csv", line(0) + line(2) + line(1) + line(3) + line(4),
       "progress.csv: line 2 is iteration 2 where iteration 1 belongs"},
      {"duplicated", "progress.csv", line(0) + line(1) + line(2) + line(2) + line(3) + line(4),
       "progress.csv: line 4 is iteration 2 where iteration 3 belongs"},
      {"short", "progress.csv", line(0) + line(1) + line(2),
       "progress.csv ends at iteration 2, before iteration 4"},
      {"blank", "progress.csv", line(0) + line(1) + "\n" + line(2) + line(3) + line(4),
       "progress.csv: line 3 does not start with an iteration number"},
      {"deleted", "progress.csv", "", "progress.csv is missing"},
      {"eval-row", "eval.csv",
       eval.substr(0, eval.find('\n') + 1) + eval.substr(eval.find("\n4,") + 1),
       "eval.csv: line 2 is iteration 4 where iteration 2 belongs"},
  };
  for (const Case& c : cases) {
    const fs::path d = fresh_dir("edited-" + c.name);
    fs::copy(clean, d, fs::copy_options::recursive);
    if (c.content.empty() && c.name == "deleted") {
      fs::remove(d / c.file);
    } else {
      std::ofstream(d / c.file, std::ios::binary) << c.content;
    }
    const std::string before = read_text(d / c.file), config = read_text(d / "config.json");
    // Extended by two iterations: the resume has rows to add.
    const auto r = run_cli("train --resume " + d.string() + " --steps 1536");
    EXPECT_EQ(r.exit_code, 1) << c.name << ": " << r.output;
    EXPECT_NE(r.output.find(c.needle), std::string::npos) << c.name << ": " << r.output;
    EXPECT_NE(r.output.find("checkpoint is at iteration 4"), std::string::npos) << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
    EXPECT_EQ(read_text(d / c.file), before) << c.name;  // nothing rewritten
    EXPECT_EQ(read_text(d / "config.json"), config) << c.name;
    fs::remove_all(d);
  }
}

TEST(FaultInjection, ResumeKeepsTheRunsSettingsAndExtendsOnlyItsLength) {
  const fs::path d = fresh_dir("resume-settings");
  fs::copy(clean_run(kRun), d, fs::copy_options::recursive);
  const std::string config = read_text(d / "config.json");
  const std::string resume = "train --resume " + d.string();
  struct Case {
    std::string args, needle;
  };
  for (const Case& c : {
           Case{" --learning-rate 0.001",
                "--learning-rate 0.001 differs from the run's config (0.0003): a resumed run "
                "keeps its settings; only --steps, --threads, --checkpoint-every, "
                "--checkpoint-seconds, --snapshot-every may change"},
           Case{" --env Quadratic-m6-k2",
                "--env Quadratic-m6-k2 differs from the run's config "
                "(Quadratic-m4-k2)"},
           Case{" --steps 2048 --epochs 3", "--epochs 3 differs from the run's config (2)"},
           Case{" --out " + d.string() + "-other", "--out cannot be used with --resume"},
           Case{" --overwrite", "--overwrite cannot be used with --resume"},
           Case{" --steps 512", "steps (512) is fewer than the 1024 steps the run has done"},
       }) {
    const auto r = run_cli(resume + c.args);
    EXPECT_EQ(r.exit_code, 1) << c.args << ": " << r.output;
    EXPECT_NE(r.output.find(c.needle), std::string::npos) << c.args << ": " << r.output;
    EXPECT_EQ(read_text(d / "config.json"), config) << c.args;
  }
  // The same values as the run's are no conflict; --steps and --threads
  // are applied and recorded.
  const auto before = rows_of(d / "progress.csv");
  const auto r = run_cli(resume + " --learning-rate 0.0003 --epochs 2 --steps 1536 --threads 2");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto after = rows_of(d / "progress.csv");
  ASSERT_EQ(after.size(), 7u);  // header and six iterations
  EXPECT_TRUE(std::equal(before.begin(), before.end(), after.begin()));
  std::ifstream in(d / "config.json");
  const auto cfg = nlohmann::json::parse(in);
  EXPECT_EQ(cfg["steps"], 1536);
  EXPECT_EQ(cfg["threads"], 2);
  EXPECT_EQ(algo::read_policy(d).iteration, 6);
  fs::remove_all(d);
}

// Logs of a run that ended before its first checkpoint are not
// overwritten without --overwrite.
TEST(FaultInjection, LogsWithoutACheckpointAreKept) {
  const fs::path d = fresh_dir("no-checkpoint");
  fs::copy(clean_run(kRun), d, fs::copy_options::recursive);
  fs::remove(d / "checkpoint.posa");
  const std::string log = read_text(d / "progress.csv");
  const auto r = run_cli(kRun + " --out " + d.string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find(d.string() +
                          " already holds a run's config.json, progress.csv, eval.csv (without a "
                          "checkpoint, so it cannot be resumed)"),
            std::string::npos)
      << r.output;
  EXPECT_EQ(read_text(d / "progress.csv"), log);
  EXPECT_EQ(run_cli(kRun + " --overwrite --out " + d.string()).exit_code, 0);
  fs::remove_all(d);
}

// Ctrl-C is acknowledged at once; a second one stops at once, with the
// last checkpoint intact and resumable.
TEST(FaultInjection, SecondCtrlCStopsAtOnceWithTheCheckpointIntact) {
  const fs::path d = fresh_dir("ctrl-c");
  // Iterations of a few seconds; the first Ctrl-C comes a second into the
  // second one (past the first's checkpoint, where a stop is taken at once).
  const std::string train =
      "train --env Hopper-v4 --envs 4 --threads 1 --steps-per-iteration 32768 --minibatches 8 "
      "--epochs 2 --checkpoint-seconds 0 --quiet --out " +
      d.string();
  const std::string out = d.string() + ".out";
  const std::string script =
      shell_quote(POSA_CLI_PATH) + " " + train + " > " + shell_quote(out) +
      " 2>&1 & pid=$!; n=0; while [ $(cat " + shell_quote((d / "progress.csv").string()) +
      " 2>/dev/null | wc -l) -lt 2 ] && [ $n -lt 6000 ]; do sleep 0.01; n=$((n+1)); done; "
      "sleep 1; kill -INT $pid; sleep 0.3; grep -c 'stopping after this iteration' " +
      shell_quote(out) + "; kill -0 $pid && echo running; kill -INT $pid; wait $pid; echo $?";
  const auto r = run_shell("bash -c " + shell_quote(script));
  EXPECT_EQ(r.output, "1\nrunning\n130\n") << r.output << read_text(out);
  EXPECT_NE(read_text(out).find("posa: stopped at once; the last checkpoint is intact"),
            std::string::npos)
      << read_text(out);
  const long iteration = algo::read_policy(d).iteration;
  EXPECT_GE(iteration, 1);
  EXPECT_NO_THROW(io::resumable_rows(d / "progress.csv", algo::progress_columns(), iteration));
  fs::remove_all(d);
  fs::remove(out);
}

// More threads than cores or than environments: trained, with a warning.
TEST(FaultInjection, TooManyThreadsAreTrainedWithAWarning) {
  const fs::path d = fresh_dir("threads");
  const auto r = run_cli(
      "train --env Quadratic-m4-k2 --envs 1 --threads 2 --steps-per-iteration 64 --minibatches 2 "
      "--epochs 1 --steps 64 --quiet --out " +
      d.string());
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("posa train: warning: --threads 2 is more than --envs 1: the extra "
                          "threads have no environment to step"),
            std::string::npos)
      << r.output;
  const unsigned cores = std::thread::hardware_concurrency();
  if (cores > 0 && cores < 256) {
    const std::string n = std::to_string(cores + 1);
    const auto many = run_cli("train --env Quadratic-m4-k2 --envs " + n + " --threads " + n +
                              " --steps-per-iteration 64 --minibatches 2 --epochs 1 --steps 64 "
                              "--quiet --overwrite --out " +
                              d.string());
    EXPECT_EQ(many.exit_code, 0) << many.output;
    EXPECT_NE(many.output.find("--threads " + n + " is more than the " + std::to_string(cores) +
                               " cores of this machine"),
              std::string::npos)
        << many.output;
  }
  fs::remove_all(d);
}

TEST(FaultInjection, InputsThatCannotBeHonouredAreRefusedByName) {
  struct Case {
    std::string args, needle;
  };
  const std::string small = "train --env Quadratic-m4-k2 --out " + fresh_dir("refused").string();
  for (const Case& c : {
           Case{"train --steps 99999999999999999999",
                "steps: '99999999999999999999' is out of range: it must be at least 1 and at "
                "most 9223372036854775807"},
           Case{"train --envs 99999999999",
                "envs: '99999999999' is out of range: it must lie "
                "in [1, 4096]"},
           Case{"train --steps-per-iteration 3000000000",
                "it must be at least 1 and at most 2147483647"},
           Case{"train --seed -1", "seed: '-1' is out of range: it must be at least 0"},
           Case{"train --epochs ten", "epochs: 'ten' is not an integer"},
           Case{"train --clip abc", "clip: 'abc' is not a number"},
           Case{small + " --steps 9223372036854775807",
                "steps (9223372036854775807) must be at most 9223372036854773759"},
           Case{small + " --policy-hidden 1000000,1000000", "this configuration needs about"},
           Case{small + " --estimator asdg --critic-replay 64 --steps-per-iteration 2000000000 "
                        "--minibatches 1 --critic-minibatches 1",
                "critic replay"},
       }) {
    const auto r = run_cli(c.args);
    EXPECT_NE(r.exit_code, 0) << c.args;
    EXPECT_NE(r.output.find(c.needle), std::string::npos) << c.args << "\n" << r.output;
    EXPECT_LE(std::count(r.output.begin(), r.output.end(), '\n'), 2) << c.args << "\n" << r.output;
  }
}

}  // namespace
}  // namespace posa
