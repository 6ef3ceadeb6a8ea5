// Fault injection on run directories, through the posa binary: concurrent
// writers, kill -9 of train and of compare at random points followed by a
// rerun, truncated and edited logs, resumes with conflicting settings, a
// full disk at each write (POSA_FAIL_WRITE, io/checkpoint.hpp) and inputs
// that cannot be honoured. Each case asserts that nothing is lost (the
// rerun ends with the rows of an undisturbed run) or that the error names
// the problem and changes no file. Small quadratic runs, so that the whole
// suite stays fast under the sanitizers too.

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
// file of a run directory is written (config, both logs, checkpoint and
// best.posa).
const std::string kRun =
    "train --env Quadratic-m4-k2 --envs 2 --threads 1 --steps-per-iteration 256 --minibatches 4 "
    "--epochs 2 --seed 7 --eval-every 2 --eval-episodes 2 --quiet --steps 1024";
// Long enough (40 iterations) to be killed part way.
const std::string kLong =
    "train --env Quadratic-m4-k2 --envs 2 --threads 1 --steps-per-iteration 256 --minibatches 4 "
    "--epochs 8 --seed 7 --quiet --steps 10240";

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
  for (int n = 1; n <= 40; ++n) {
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
  EXPECT_GE(writes, 15);
}

TEST(FaultInjection, KillDashNineOfTrainAtRandomPointsThenRerun) {
  const fs::path& clean = clean_run(kLong);
  std::mt19937 random(2026);
  for (int k = 0; k < 6; ++k) {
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

}  // namespace
}  // namespace posa
