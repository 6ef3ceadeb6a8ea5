#include "posa/estimator/preset.hpp"

#include <charconv>

#include "posa/core/error.hpp"

namespace posa::estimator {

const char* preset_name(Preset p) {
  switch (p) {
    case Preset::kPpo:
      return "ppo";
    case Preset::kGadb:
      return "gadb";
    case Preset::kAdfb:
      return "adfb";
    case Preset::kAsdg:
      return "asdg";
  }
  return "?";
}

Preset parse_preset(const std::string& name) {
  for (Preset p : {Preset::kPpo, Preset::kGadb, Preset::kAdfb, Preset::kAsdg})
    if (name == preset_name(p)) return p;
  throw Error("unknown estimator '" + name + "' (allowed: " + preset_names() + ")");
}

Baseline parse_baseline(const std::string& name) {
  if (name == "none") return Baseline::kNone;
  if (name == "rb") return Baseline::kRb;
  if (name == "stein") return Baseline::kStein;
  throw Error("unknown baseline '" + name + "' (allowed: none, rb, stein)");
}

const char* baseline_name(Baseline b) {
  switch (b) {
    case Baseline::kNone:
      return "none";
    case Baseline::kRb:
      return "rb";
    case Baseline::kStein:
      return "stein";
  }
  return "?";
}

std::string to_string(const Subspaces& s) {
  switch (s.kind) {
    case Subspaces::Kind::kAuto:
      return "auto";
    case Subspaces::Kind::kTrue:
      return "true";
    case Subspaces::Kind::kCount:
      break;
  }
  return std::to_string(s.count);
}

Subspaces parse_subspaces(const std::string& text) {
  if (text == "auto") return {.kind = Subspaces::Kind::kAuto};
  if (text == "true") return {.kind = Subspaces::Kind::kTrue};
  int k = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), k);
  POSA_REQUIRE(ec == std::errc() && end == text.data() + text.size() && k >= 1,
               "subspaces '" + text + "' is not a positive number, 'auto' or 'true'");
  return {.kind = Subspaces::Kind::kCount, .count = k};
}

const char* preset_names() {
  return "ppo, gadb, adfb, asdg";
}

namespace {

// Each preset's own choices (ESTIMATORS.md).
EstimatorSpec preset_defaults(Preset preset, int act_dim) {
  using K = Subspaces::Kind;
  EstimatorSpec s;
  s.preset = preset;
  switch (preset) {
    case Preset::kPpo:
      s.subspaces = {K::kCount, 1};
      s.baseline = Baseline::kNone;
      s.covariance = policy::Covariance::kDiag;
      break;
    case Preset::kGadb:
      s.subspaces = {K::kCount, 1};
      s.baseline = Baseline::kStein;
      s.covariance = policy::Covariance::kBlock;
      break;
    case Preset::kAdfb:
      s.subspaces = {K::kCount, act_dim};
      s.baseline = Baseline::kRb;
      s.covariance = policy::Covariance::kDiag;
      break;
    case Preset::kAsdg:
      s.subspaces = {K::kAuto, 1};
      s.baseline = Baseline::kRb;
      s.covariance = policy::Covariance::kBlock;
      break;
  }
  return s;
}

}  // namespace

EstimatorSpec resolve_estimator(Preset preset, std::optional<Subspaces> subspaces,
                                std::optional<Baseline> baseline,
                                std::optional<policy::Covariance> covariance, int act_dim) {
  POSA_REQUIRE(act_dim >= 1, "the action space must have at least one dimension");
  EstimatorSpec s = preset_defaults(preset, act_dim);
  if (subspaces) s.subspaces = *subspaces;
  if (baseline) s.baseline = *baseline;
  if (covariance) s.covariance = *covariance;
  switch (s.subspaces.kind) {
    case Subspaces::Kind::kAuto:
      s.source = PartitionSource::kLearned;
      s.fixed_k = 0;
      break;
    case Subspaces::Kind::kTrue:
      s.source = PartitionSource::kTrue;
      s.fixed_k = 0;
      break;
    case Subspaces::Kind::kCount: {
      const int k = s.subspaces.count;
      POSA_REQUIRE(k >= 1 && k <= act_dim, "subspaces " + std::to_string(k) + " must lie in 1.." +
                                               std::to_string(act_dim) +
                                               " (the action dimensions), or be auto or true");
      s.fixed_k = k;
      // K = 1 and K = m have one partition each; anything between is learned.
      s.source = (k == 1 || k == act_dim) ? PartitionSource::kFixed : PartitionSource::kLearned;
      break;
    }
  }
  return s;
}

Partition initial_partition(const EstimatorSpec& estimator, int act_dim,
                            const std::optional<Partition>& true_partition,
                            const std::string& env_id) {
  switch (estimator.source) {
    case PartitionSource::kFixed:
      return estimator.fixed_k == 1 ? Partition::single_block(act_dim)
                                    : Partition::singletons(act_dim);
    case PartitionSource::kTrue:
      POSA_REQUIRE(true_partition.has_value(),
                   "subspaces true: environment " + env_id + " has no known partition");
      return *true_partition;
    case PartitionSource::kLearned:
      break;
  }
  return Partition::single_block(act_dim);
}

}  // namespace posa::estimator
