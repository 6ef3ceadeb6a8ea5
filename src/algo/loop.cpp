#include "posa/algo/loop.hpp"

#include <unistd.h>

#include <chrono>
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

// Seconds on the hooks' clock, else on the steady clock.
double now(const LoopHooks& hooks) {
  if (hooks.clock) return hooks.clock();
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// Whether iteration `iteration` owes its ordinary checkpoint:
// checkpoint_every iterations and checkpoint_seconds of wall clock since
// the last save. The clocks are one per rank, so the ranks agree through
// comm.any and save together (a save is a collective).
bool checkpoint_due(const RunSpec& spec, int iteration, double since_save,
                    dist::Communicator& comm) {
  if (iteration % spec.checkpoint_every != 0) return false;
  return spec.checkpoint_seconds <= 0 || comm.any(since_save >= spec.checkpoint_seconds);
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
  double saved_at = now(hooks);
  const auto stop = [&] { return comm.any(hooks.stop && hooks.stop()); };
  while (!trainer.done() && !stop()) {
    const long steps_before = trainer.total_steps();
    const IterationStats s = trainer.iterate();
    if (dir != nullptr) dir->log(s);
    const bool snapshot = passes_multiple(steps_before, s.total_steps, spec.snapshot_every);
    if (snapshot || trainer.done() ||
        checkpoint_due(spec, s.iteration, now(hooks) - saved_at, comm)) {
      save(trainer, dir, ck, snapshot);
      saved_at = now(hooks);
    }
    if (hooks.after_iteration) hooks.after_iteration(s);
  }
  if (trainer.done()) return LoopEnd::kDone;
  save(trainer, dir, ck);
  return LoopEnd::kStopped;
}

}  // namespace posa::algo
