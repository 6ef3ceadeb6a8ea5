#include "posa/estimator/preset.hpp"

#include <charconv>

#include "posa/core/error.hpp"

namespace posa::estimator {

constexpr NamedValue<Preset> kPresets[] = {{Preset::kPpo, "ppo"},
                                           {Preset::kGadb, "gadb"},
                                           {Preset::kAdfb, "adfb"},
                                           {Preset::kAsdg, "asdg"}};
POSA_DEFINE_ENUM_NAMES(Preset, kPresets, "estimator", parse_preset, preset_name)

constexpr NamedValue<Baseline> kBaselines[] = {
    {Baseline::kNone, "none"}, {Baseline::kRb, "rb"}, {Baseline::kStein, "stein"}};
POSA_DEFINE_ENUM_NAMES(Baseline, kBaselines, "baseline", parse_baseline, baseline_name)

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
  static const std::string names = choices_of(all_names(Preset{}));
  return names.c_str();
}

namespace {

// Each preset's own choices (docs/ESTIMATORS.md); a count of 0 blocks is one
// block per action dimension.
struct PresetChoices {
  Preset preset;
  Subspaces subspaces;
  Baseline baseline;
  policy::Covariance covariance;
};
constexpr PresetChoices kPresetChoices[] = {
    {Preset::kPpo, {Subspaces::Kind::kCount, 1}, Baseline::kNone, policy::Covariance::kDiag},
    {Preset::kGadb, {Subspaces::Kind::kCount, 1}, Baseline::kStein, policy::Covariance::kBlock},
    {Preset::kAdfb, {Subspaces::Kind::kCount, 0}, Baseline::kRb, policy::Covariance::kDiag},
    {Preset::kAsdg, {Subspaces::Kind::kAuto, 1}, Baseline::kRb, policy::Covariance::kBlock}};

EstimatorSpec preset_defaults(Preset preset, int act_dim) {
  for (const PresetChoices& c : kPresetChoices) {
    if (c.preset != preset) continue;
    EstimatorSpec s;
    s.preset = preset;
    s.subspaces = c.subspaces;
    if (s.subspaces.kind == Subspaces::Kind::kCount && s.subspaces.count == 0)
      s.subspaces.count = act_dim;
    s.baseline = c.baseline;
    s.covariance = c.covariance;
    return s;
  }
  throw Error("unknown estimator preset " + std::to_string(static_cast<int>(preset)));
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
