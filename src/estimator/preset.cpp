#include "posa/estimator/preset.hpp"

#include <charconv>

#include "posa/core/error.hpp"

namespace posa::estimator {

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

const char* preset_names() {
  return "ppo, gadb, adfb, asdg";
}

EstimatorSpec resolve_estimator(const std::string& name, const std::string& subspaces,
                                const std::string& baseline, const std::string& covariance,
                                int act_dim) {
  POSA_REQUIRE(act_dim >= 1, "the action space must have at least one dimension");
  EstimatorSpec s;
  s.preset = name;
  std::string k_text;
  if (name == "ppo") {
    k_text = "1";
    s.baseline = Baseline::kNone;
    s.covariance = policy::Covariance::kDiag;
  } else if (name == "gadb") {
    k_text = "1";
    s.baseline = Baseline::kStein;
    s.covariance = policy::Covariance::kBlock;
  } else if (name == "adfb") {
    k_text = std::to_string(act_dim);
    s.baseline = Baseline::kRb;
    s.covariance = policy::Covariance::kDiag;
  } else if (name == "asdg") {
    k_text = "auto";
    s.baseline = Baseline::kRb;
    s.covariance = policy::Covariance::kBlock;
  } else {
    throw Error("unknown estimator '" + name + "' (allowed: " + preset_names() + ")");
  }
  if (!subspaces.empty()) k_text = subspaces;
  if (!baseline.empty()) s.baseline = parse_baseline(baseline);
  if (!covariance.empty()) s.covariance = policy::parse_covariance(covariance);

  if (k_text == "auto") {
    s.source = PartitionSource::kLearned;
    s.fixed_k = 0;
  } else if (k_text == "true") {
    s.source = PartitionSource::kTrue;
    s.fixed_k = 0;
  } else {
    int k = 0;
    const auto [end, ec] = std::from_chars(k_text.data(), k_text.data() + k_text.size(), k);
    POSA_REQUIRE(ec == std::errc() && end == k_text.data() + k_text.size(),
                 "--subspaces '" + k_text + "' is not a number, 'auto' or 'true'");
    POSA_REQUIRE(k >= 1 && k <= act_dim, "--subspaces " + k_text + " must lie in 1.." +
                                             std::to_string(act_dim) +
                                             " (the action dimensions), or be 'auto' or 'true'");
    s.fixed_k = k;
    // K = 1 and K = m have one partition each; anything between is learned.
    s.source = (k == 1 || k == act_dim) ? PartitionSource::kFixed : PartitionSource::kLearned;
  }
  s.subspaces = k_text;
  return s;
}

}  // namespace posa::estimator
