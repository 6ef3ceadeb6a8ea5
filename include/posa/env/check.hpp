#pragma once
// The checks a user runs on a task before training it (posa check-env):
// each exercises one rule of the Env contract (posa/env/env.hpp) and says
// what it found.
//
//   sizes and bounds          obs_dim, act_dim, horizon >= 1; action_low and
//                             action_high have act_dim entries, none NaN,
//                             low <= high; default_discount in [0, 1]; two
//                             instances report the same sizes
//   reset is reproducible     two instances reset with one seed and stepped
//                             with one action sequence give the same episode
//                             bit for bit, and so does a second reset of one
//   observations finite       every observation value is written and finite,
//                             every reward finite
//   truncation at the horizon elapsed_steps counts the steps; truncated comes
//                             exactly at the horizon (skipped when every
//                             episode tried terminates before it)
//   terminated xor truncated  never both set on one step
//   state save and load       a mid-episode save_state, loaded by a fresh
//                             instance, continues bit for bit
//   bad actions refused       a wrong-size action, and one holding NaN or
//                             infinity, are Errors
//   actions clipped           an action beyond the bounds acts as the bound
//                             (skipped for unbounded dims)
//   true partition            where the task gives one, it covers each action
//                             dimension exactly once
//
// Actions are drawn uniformly within the bounds (standard normal where a
// bound is infinite) from a generator seeded by CheckOptions::seed, so a
// report is reproducible.

#include <cstdint>
#include <string>
#include <vector>

#include "posa/env/registry.hpp"

namespace posa::env {

enum class Verdict { kPass, kFail, kSkip };

struct CheckResult {
  std::string name;  // as in the table above
  Verdict verdict = Verdict::kPass;
  std::string detail;  // what was found (why it failed, or was skipped)
};

struct CheckReport {
  std::string id;
  std::vector<CheckResult> checks;  // in the order of the table
  [[nodiscard]] bool passed() const;
  [[nodiscard]] std::vector<std::string> failures() const;  // names of failed checks
};

struct CheckOptions {
  std::uint64_t seed = 1;
  int compare_steps = 200;   // steps compared by the reproducibility and state checks
  int episodes = 3;          // episodes tried to reach the horizon
  int max_horizon = 100000;  // longer horizons are not run to their end (skipped)
};

// Runs every check on instances from `make`. Never throws for a fault of
// the task: an exception the task throws fails the check that met it.
CheckReport check_env(const EnvFactory& make, const CheckOptions& options = {});

// The names of the checks, in order.
const std::vector<std::string>& check_names();

const char* verdict_name(Verdict v);  // "pass", "FAIL", "skip"

}  // namespace posa::env
