// The training loop as library code: a run directory, hooks, a stop
// request and resume give the run that `posa train` gives; a saved policy
// reads back without its run.

#include <gtest/gtest.h>

#include <algorithm>
#include <csignal>
#include <fstream>

#include "cli_runner.hpp"
#include "error_matchers.hpp"
#include "golden.hpp"
#include "posa/algo/loop.hpp"
#include "posa/algo/run_dir.hpp"
#include "posa/algo/saved_policy.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/io/checkpoint.hpp"
#include "small_spec.hpp"

namespace posa::algo {
namespace {

namespace fs = std::filesystem;

RunSpec small_spec() {
  RunSpec s = testing::small_spec("Quadratic-m6-k2", "asdg", 6);
  s.partition_warmup = 1;
  return s;
}

TEST(Loop, StopsWhenAskedAndResumesToTheUninterruptedRun) {
  const fs::path straight = testing::fresh_dir("loop-straight"),
                 cut = testing::fresh_dir("loop-cut");
  {
    Trainer t(small_spec());
    RunDirectory dir = RunDirectory::create(straight, false);
    dir.start(t.spec(), -1);
    int seen = 0;
    LoopHooks hooks;
    hooks.after_iteration = [&](const IterationStats& s) { EXPECT_EQ(s.iteration, ++seen); };
    EXPECT_EQ(run_loop(t, &dir, hooks), LoopEnd::kDone);
    EXPECT_EQ(seen, 6);
  }
  {
    Trainer t(small_spec());
    RunDirectory dir = RunDirectory::create(cut, false);
    dir.start(t.spec(), -1);
    LoopHooks hooks;
    hooks.stop = [&] { return t.iteration() == 2; };
    EXPECT_EQ(run_loop(t, &dir, hooks), LoopEnd::kStopped);
  }
  EXPECT_EQ(read_policy(cut).iteration, 2);  // the stop saved
  {
    auto resumed = resume_trainer(cut, dist::single_process());
    RunDirectory dir = RunDirectory::open(cut);
    dir.start(resumed->spec(), resumed->iteration());
    EXPECT_EQ(run_loop(*resumed, &dir, {}), LoopEnd::kDone);
    // While it is open, no other writer (tests/test_run_dir_lock.cpp).
    testing::expect_error([&] { (void)RunDirectory::create(cut, true); }, {"is being written"});
  }
  EXPECT_EQ(testing::compare_with_golden(cut / "progress.csv", straight / "progress.csv"), "");
  // A second run into the same directory is refused; overwriting is asked for.
  testing::expect_error([&] { (void)RunDirectory::create(cut, false); }, {"already holds a run"});
  EXPECT_NO_THROW((void)RunDirectory::create(cut, true));
  EXPECT_FALSE(fs::exists(cut / "checkpoint.posa"));
  testing::expect_error([&] { (void)RunDirectory::open(cut); }, {"no checkpoint.posa"});
  fs::remove_all(straight);
  fs::remove_all(cut);
}

// The ordinary checkpoint waits for checkpoint_every iterations and
// checkpoint_seconds of the loop's clock since the last save; the last
// iteration saves whatever the clock says.
TEST(Loop, CheckpointsOnceItsIntervalHasPassed) {
  const auto saved_after_each = [](double seconds) {
    const fs::path d = testing::fresh_dir("loop-interval");
    RunSpec spec = small_spec();  // 6 iterations
    spec.checkpoint_every = 2;
    spec.checkpoint_seconds = seconds;
    Trainer t(spec);
    RunDirectory dir = RunDirectory::create(d, false);
    dir.start(t.spec(), -1);
    double clock = 100;
    std::vector<int> saved;  // the checkpoint's iteration after each iteration
    LoopHooks hooks;
    hooks.clock = [&] { return clock; };
    hooks.after_iteration = [&](const IterationStats&) {
      saved.push_back(read_policy(d).iteration);
      clock += 4;  // every iteration takes four seconds
    };
    EXPECT_EQ(run_loop(t, &dir, hooks), LoopEnd::kDone);
    fs::remove_all(d);
    return saved;
  };
  EXPECT_EQ(saved_after_each(0), (std::vector<int>{0, 2, 2, 4, 4, 6}));
  // 4 s since the save at 0 as iteration 2 ends, 12 s as 4 ends; 6 is the last.
  EXPECT_EQ(saved_after_each(10), (std::vector<int>{0, 0, 0, 4, 4, 6}));
  EXPECT_EQ(saved_after_each(1e9), (std::vector<int>{0, 0, 0, 0, 0, 6}));
}

// snapshot_every keeps the checkpoint each time the run passes a multiple
// of it; each snapshot is the checkpoint a run stopped there would have.
TEST(Loop, KeepsSnapshotsThatAreTheCheckpointsOfTheirIteration) {
  const fs::path kept = testing::fresh_dir("loop-snapshots"),
                 cut = testing::fresh_dir("loop-snapshot-cut");
  RunSpec spec = small_spec();
  spec.snapshot_every = 500;  // passed at iterations 2, 4 and 6 of 256 steps
  {
    Trainer t(spec);
    RunDirectory dir = RunDirectory::create(kept, false);
    dir.start(t.spec(), -1);
    EXPECT_EQ(run_loop(t, &dir, {}), LoopEnd::kDone);
  }
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(kept / "snapshots"))
    names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"steps_000000512.posa", "steps_000001024.posa",
                                             "steps_000001536.posa"}));
  {
    Trainer t(spec);
    RunDirectory dir = RunDirectory::create(cut, false);
    dir.start(t.spec(), -1);
    LoopHooks hooks;
    hooks.stop = [&] { return t.iteration() == 2; };
    EXPECT_EQ(run_loop(t, &dir, hooks), LoopEnd::kStopped);
  }
  // The same state (a checkpoint's bytes also hold the wall time).
  const auto same_policy = [](const SavedPolicy& a, const SavedPolicy& b) {
    EXPECT_EQ(a.iteration, b.iteration);
    EXPECT_EQ(a.policy.params(), b.policy.params());
    EXPECT_EQ(a.obs_norm.stats().mean(), b.obs_norm.stats().mean());
  };
  const auto snapshot = [&](const char* name) {
    return read_policy(io::Checkpoint::read(kept / "snapshots" / name));
  };
  same_policy(snapshot("steps_000000512.posa"), read_policy(cut));
  EXPECT_EQ(snapshot("steps_000000512.posa").iteration, 2);
  same_policy(snapshot("steps_000001536.posa"), read_policy(kept));
}

TEST(Loop, SignalsAskToStopWhileInstalled) {
  {
    const StopOnSignals signals;
    EXPECT_FALSE(StopOnSignals::requested());
    std::raise(SIGINT);  // handled: the process goes on
    EXPECT_TRUE(StopOnSignals::requested());
    testing::expect_error([] { StopOnSignals again; }, {"already installed"});
  }
  const StopOnSignals fresh;  // a new one starts unasked
  EXPECT_FALSE(StopOnSignals::requested());
}

TEST(SavedPolicy, ReadsThePolicyAndNormaliserOfACheckpoint) {
  Trainer t(small_spec());
  t.iterate();
  t.iterate();
  const io::Checkpoint ck = t.checkpoint();
  const SavedPolicy saved = read_policy(ck);
  EXPECT_EQ(saved.iteration, 2);
  EXPECT_EQ(saved.total_steps, 512);
  EXPECT_EQ(saved.spec.env, "Quadratic-m6-k2");
  EXPECT_EQ(saved.policy.params(), t.policy().params());
  EXPECT_EQ(saved.policy.partition(), t.policy().partition());
  EXPECT_EQ(saved.obs_norm.stats().mean(), t.obs_normalizer().stats().mean());
  EXPECT_EQ(saved.obs_norm.stats().count(), t.obs_normalizer().stats().count());
  io::Checkpoint broken = ck;
  broken.set("policy", {1, 2, 3});
  EXPECT_THROW((void)read_policy(broken), Error);
}

}  // namespace
}  // namespace posa::algo
