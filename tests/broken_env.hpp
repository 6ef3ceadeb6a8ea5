#pragma once
// A small task with one deliberate fault of the Env contract at a time,
// for the check-env tests (posa/env/check.hpp). Without a fault it keeps
// every rule: two point masses on a line, each pushed by its own action,
//   v_i += dt a_i,  x_i += dt v_i,  r = -(x_0^2 + x_1^2) - 0.01 |a|^2,
// observation (x_0, v_0, x_1, v_1), actions in [-1, 1], reset x_i ~ U(-1, 1),
// v = 0, horizon 50, true partition {0}|{1}. It never terminates.

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "posa/core/error.hpp"
#include "posa/core/rng.hpp"
#include "posa/env/env.hpp"
#include "posa/io/bytes.hpp"

namespace posa::testing {

enum class Fault {
  kNone,
  kBounds,             // a low bound above its high bound
  kSeedIgnored,        // reset draws from a generator that goes on across episodes
  kNoTruncation,       // never says truncated
  kBothFlags,          // terminated and truncated together at the horizon
  kNanObservation,     // a NaN in the observation of step 3
  kStateLost,          // save_state leaves out the velocities
  kAcceptsBadActions,  // takes any size and non-finite values
  kNoClipping,         // uses actions beyond the bounds as they are
  kBadPartition,       // a true partition of one dimension too few
};

inline const std::vector<std::pair<std::string, Fault>>& fault_names() {
  static const std::vector<std::pair<std::string, Fault>> names{
      {"none", Fault::kNone},           {"bounds", Fault::kBounds},
      {"seed", Fault::kSeedIgnored},    {"truncation", Fault::kNoTruncation},
      {"flags", Fault::kBothFlags},     {"nan", Fault::kNanObservation},
      {"state", Fault::kStateLost},     {"actions", Fault::kAcceptsBadActions},
      {"clipping", Fault::kNoClipping}, {"partition", Fault::kBadPartition}};
  return names;
}

inline Fault parse_fault(const std::string& name) {
  for (const auto& [n, f] : fault_names())
    if (n == name) return f;
  throw Error("Broken-v0: unknown fault '" + name + "'");
}

class BrokenEnv final : public env::Env {
 public:
  explicit BrokenEnv(Fault fault)
      : fault_(fault), low_(VectorD::Constant(2, -1.0)), high_(VectorD::Constant(2, 1.0)) {
    if (fault_ == Fault::kBounds) low_[1] = 2.0;
  }

  [[nodiscard]] std::string id() const override { return "Broken-v0"; }
  [[nodiscard]] Index obs_dim() const override { return 4; }
  [[nodiscard]] Index act_dim() const override { return 2; }
  [[nodiscard]] const VectorD& action_low() const override { return low_; }
  [[nodiscard]] const VectorD& action_high() const override { return high_; }
  [[nodiscard]] int horizon() const override { return 50; }
  [[nodiscard]] std::optional<Partition> true_partition() const override {
    if (fault_ == Fault::kBadPartition) return Partition::single_block(1);
    return Partition(2, {{0}, {1}});
  }

  void reset(std::uint64_t seed, std::span<double> obs) override {
    Rng rng = fault_ == Fault::kSeedIgnored ? Rng(seed + episodes_, 0) : Rng(seed, 0);
    ++episodes_;
    for (int i = 0; i < 2; ++i) {
      x_[i] = rng.uniform(-1.0, 1.0);
      v_[i] = 0.0;
    }
    steps_ = 0;
    observe(obs);
  }

  env::StepResult step(std::span<const double> action, std::span<double> obs) override {
    double a[2] = {0.0, 0.0};
    take(action, a);
    env::StepResult r;
    for (int i = 0; i < 2; ++i) {
      v_[i] += kDt * a[i];
      x_[i] += kDt * v_[i];
      r.reward -= x_[i] * x_[i] + 0.01 * a[i] * a[i];
    }
    ++steps_;
    r.truncated = steps_ >= horizon() && fault_ != Fault::kNoTruncation;
    r.terminated = steps_ >= horizon() && fault_ == Fault::kBothFlags;
    observe(obs);
    if (fault_ == Fault::kNanObservation && steps_ == 3)
      obs[0] = std::numeric_limits<double>::quiet_NaN();
    return r;
  }

  [[nodiscard]] int elapsed_steps() const override { return steps_; }

  void save_state(io::ByteWriter& out) const override {
    for (int i = 0; i < 2; ++i) {
      out.put(x_[i]);
      out.put(fault_ == Fault::kStateLost ? 0.0 : v_[i]);
    }
    out.put(steps_);
  }
  void load_state(io::ByteReader& in) override {
    for (int i = 0; i < 2; ++i) {
      x_[i] = in.get<double>();
      v_[i] = in.get<double>();
    }
    steps_ = in.get<int>();
  }

 private:
  static constexpr double kDt = 0.05;

  void take(std::span<const double> action, double* a) const {
    if (fault_ == Fault::kAcceptsBadActions) {
      for (std::size_t i = 0; i < std::min<std::size_t>(2, action.size()); ++i)
        a[i] = std::isfinite(action[i]) ? std::clamp(action[i], -1.0, 1.0) : 0.0;
      return;
    }
    if (fault_ == Fault::kNoClipping) {
      POSA_REQUIRE(action.size() == 2, "Broken-v0: wrong action size");
      for (int i = 0; i < 2; ++i) {
        POSA_REQUIRE(std::isfinite(action[static_cast<std::size_t>(i)]),
                     "Broken-v0: non-finite action");
        a[i] = action[static_cast<std::size_t>(i)];
      }
      return;
    }
    env::validate_and_clip(*this, action, std::span<double>(a, 2));
  }

  void observe(std::span<double> obs) const {
    obs[0] = x_[0];
    obs[1] = v_[0];
    obs[2] = x_[1];
    obs[3] = v_[1];
  }

  Fault fault_;
  VectorD low_, high_;
  double x_[2] = {0.0, 0.0};
  double v_[2] = {0.0, 0.0};
  int steps_ = 0;
  std::uint64_t episodes_ = 0;
};

}  // namespace posa::testing
