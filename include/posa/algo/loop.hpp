#pragma once
// The training loop of a run directory, as steps stacked around
// Trainer::iterate(): the progress row, the checkpoint every
// checkpoint_every iterations once checkpoint_seconds have passed since the
// last one, and at the end, the snapshots (a kept copy
// of the checkpoint each time the steps pass a multiple of
// snapshot_every), the stop request (Ctrl-C),
// and the caller's own hooks. `posa train` is this loop with a progress
// line; a library user gets the same run directory, resume and signal
// handling.

#include <atomic>
#include <functional>

#include "posa/algo/run_dir.hpp"
#include "posa/algo/stats.hpp"
#include "posa/algo/trainer.hpp"

namespace posa::algo {

// SIGINT and SIGTERM, while an object of this class lives, ask the loop to
// stop at the end of the iteration (and save) instead of killing the
// process; the first is acknowledged on stderr at once, since an
// iteration can take a while. A second one ends the process at once
// (exit status 130) with the last checkpoint as it was. One at a time.
class StopOnSignals {
 public:
  StopOnSignals();
  ~StopOnSignals();
  StopOnSignals(const StopOnSignals&) = delete;
  StopOnSignals& operator=(const StopOnSignals&) = delete;
  [[nodiscard]] static bool requested();
};

struct LoopHooks {
  // After every iteration, once its row is logged and any checkpoint saved.
  std::function<void(const IterationStats&)> after_iteration;
  // Asked before every iteration; true stops the run (saved). In a
  // distributed run the ranks stop together when any asks.
  std::function<bool()> stop;
  // The clock checkpoint_seconds is measured on, in seconds; null: the
  // steady clock.
  std::function<double()> clock;
};

enum class LoopEnd { kDone, kStopped };

// Runs `trainer` to its last iteration or a stop. `dir` (null on the ranks
// that do not write) gets every row and the checkpoints; a collective in a
// distributed run. A fresh run (iteration 0) saves its first checkpoint
// before the first iteration.
LoopEnd run_loop(Trainer& trainer, RunDirectory* dir, const LoopHooks& hooks);

}  // namespace posa::algo
