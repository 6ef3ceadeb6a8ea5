#include "posa/algo/loop.hpp"

#include <unistd.h>

#include <csignal>

#include "posa/core/error.hpp"
#include "posa/io/checkpoint.hpp"

namespace posa::algo {
namespace {

std::atomic<bool> g_stop{false};
std::atomic<bool> g_installed{false};

// Async-signal-safe: an atomic, write(2) and _exit(2) only. Stopping at
// once loses no saved state: every file of a run directory is replaced
// atomically or appended by whole rows, and rows after the checkpoint are
// dropped on resume.
extern "C" void on_stop_signal(int) {
  if (g_stop.exchange(true)) {
    static const char now[] = "\nposa: stopped at once; the last checkpoint is intact\n";
    const ssize_t n = write(STDERR_FILENO, now, sizeof now - 1);
    (void)n;
    _exit(130);
  }
  static const char ack[] =
      "\nposa: stopping after this iteration (saved); Ctrl-C again to stop now without saving "
      "this iteration\n";
  const ssize_t n = write(STDERR_FILENO, ack, sizeof ack - 1);
  (void)n;
}

using Handler = void (*)(int);
Handler g_previous_int = SIG_DFL, g_previous_term = SIG_DFL;

// A collective: every rank checkpoints, rank 0 writes; with `snapshot`
// also the copy under DIR/snapshots.
// `ck` keeps the sections' memory from one save to the next.
void save(const Trainer& trainer, const RunDirectory* dir, io::Checkpoint& ck,
          bool snapshot = false) {
  trainer.checkpoint(ck);
  if (dir == nullptr) return;
  dir->save(ck);
  if (snapshot) dir->save_snapshot(ck, trainer.total_steps());
}

// Whether the steps from `before` to `after` pass a multiple of `every`
// (never when every is 0).
bool passes_multiple(long before, long after, long every) {
  return every > 0 && after / every > before / every;
}

}  // namespace

StopOnSignals::StopOnSignals() {
  POSA_REQUIRE(!g_installed.exchange(true), "StopOnSignals is already installed");
  g_stop.store(false);
  g_previous_int = std::signal(SIGINT, on_stop_signal);
  g_previous_term = std::signal(SIGTERM, on_stop_signal);
}

StopOnSignals::~StopOnSignals() {
  std::signal(SIGINT, g_previous_int);
  std::signal(SIGTERM, g_previous_term);
  g_installed.store(false);
}

bool StopOnSignals::requested() {
  return g_stop.load();
}

LoopEnd run_loop(Trainer& trainer, RunDirectory* dir, const LoopHooks& hooks) {
  dist::Communicator& comm = trainer.communicator();
  const RunSpec& spec = trainer.spec();
  io::Checkpoint ck;
  if (trainer.iteration() == 0) save(trainer, dir, ck);
  const auto stop = [&] { return comm.any(hooks.stop && hooks.stop()); };
  while (!trainer.done() && !stop()) {
    const long steps_before = trainer.total_steps();
    const IterationStats s = trainer.iterate();
    if (dir != nullptr) dir->log(s);
    const bool snapshot = passes_multiple(steps_before, s.total_steps, spec.snapshot_every);
    if (snapshot || s.iteration % spec.checkpoint_every == 0 || trainer.done())
      save(trainer, dir, ck, snapshot);
    if (hooks.after_iteration) hooks.after_iteration(s);
  }
  if (trainer.done()) return LoopEnd::kDone;
  save(trainer, dir, ck);
  return LoopEnd::kStopped;
}

}  // namespace posa::algo
