#pragma once
// The four estimator presets of ESTIMATORS.md as one specification of the
// unified per-block surrogate: which partition, which baseline, which
// covariance. Every part can be overridden, so an ablation is one flag away.

#include <string>

#include "posa/policy/gaussian_policy.hpp"

namespace posa::estimator {

enum class Baseline { kNone, kRb, kStein };
Baseline parse_baseline(const std::string& name);  // "none", "rb" or "stein"
const char* baseline_name(Baseline b);

// Where the partition comes from.
enum class PartitionSource {
  kFixed,    // K = 1 or K = m, or a fixed K = 1 before learning starts
  kLearned,  // from the critic's action Hessian (fixed K or auto)
  kTrue,     // the environment's known partition (an oracle ablation)
};

struct EstimatorSpec {
  std::string preset;     // ppo, gadb, adfb or asdg
  std::string subspaces;  // as resolved: "1", "<m>", "<K>", "auto" or "true"
  PartitionSource source = PartitionSource::kFixed;
  int fixed_k = 1;  // K of a fixed partition or of a learned one with fixed K; 0 = auto
  Baseline baseline = Baseline::kNone;
  policy::Covariance covariance = policy::Covariance::kDiag;

  [[nodiscard]] bool needs_critic() const {
    return baseline != Baseline::kNone || source == PartitionSource::kLearned;
  }
};

// The preset names, for help texts and errors.
const char* preset_names();

// Resolves preset `name` for an action space of act_dim dims with the
// overrides (empty = the preset's choice): subspaces "K", "auto" or "true";
// baseline "none" | "rb" | "stein"; covariance "diag" | "block". Errors name
// the bad value and the allowed ones.
EstimatorSpec resolve_estimator(const std::string& name, const std::string& subspaces,
                                const std::string& baseline, const std::string& covariance,
                                int act_dim);

}  // namespace posa::estimator
