#pragma once
// The four estimator presets of docs/ESTIMATORS.md as one specification of the
// unified per-block surrogate: which partition, which baseline, which
// covariance. Every part can be overridden, so an ablation is one setting
// away.

#include <optional>
#include <string>

#include "posa/core/enum_names.hpp"
#include "posa/partition/partition.hpp"
#include "posa/policy/gaussian_policy.hpp"

namespace posa::estimator {

enum class Preset { kPpo, kGadb, kAdfb, kAsdg };
const char* preset_name(Preset p);  // "ppo", "gadb", "adfb", "asdg"
// An Error naming `name` and the presets for anything else.
Preset parse_preset(const std::string& name);
std::span<const NamedValue<Preset>> all_names(Preset);

enum class Baseline { kNone, kRb, kStein };
Baseline parse_baseline(const std::string& name);  // "none", "rb" or "stein"
const char* baseline_name(Baseline b);
std::span<const NamedValue<Baseline>> all_names(Baseline);

// The number of action blocks K asked for: a count, learned (auto), or the
// task's known partition (true).
struct Subspaces {
  enum class Kind { kCount, kAuto, kTrue };
  Kind kind = Kind::kCount;
  int count = 1;  // K, for kCount
  bool operator==(const Subspaces&) const = default;
};
std::string to_string(const Subspaces& s);  // "3", "auto" or "true"
// Parses "K", "auto" or "true"; an Error naming the text otherwise.
Subspaces parse_subspaces(const std::string& text);

// Where the partition comes from.
enum class PartitionSource {
  kFixed,    // K = 1 or K = m, or a fixed K = 1 before learning starts
  kLearned,  // from the critic's action Hessian (fixed K or auto)
  kTrue,     // the environment's known partition (an oracle ablation)
};

struct EstimatorSpec {
  Preset preset = Preset::kPpo;
  Subspaces subspaces;  // as resolved: 1, m, K, auto or true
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

// Resolves `preset` for an action space of act_dim dims with the overrides
// (unset = the preset's choice). An Error names a K outside 1..act_dim.
EstimatorSpec resolve_estimator(Preset preset, std::optional<Subspaces> subspaces,
                                std::optional<Baseline> baseline,
                                std::optional<policy::Covariance> covariance, int act_dim);

// The partition a run starts from: the fixed one (K = 1 or K = m), the
// environment's true one (`true_partition`; an Error naming `env_id` when
// it has none), or K = 1 while a learned partition warms up.
Partition initial_partition(const EstimatorSpec& estimator, int act_dim,
                            const std::optional<Partition>& true_partition,
                            const std::string& env_id);

}  // namespace posa::estimator
