#pragma once
// The variance instrument of docs/ESTIMATORS.md, "Verification": on a quadratic
// task (whose policy gradient is known in closed form), a fixed policy and
// fixed states, many independent action draws give many single-batch
// gradient estimates per estimator; their mean against the true gradient is
// the bias, their spread the variance.

#include <optional>
#include <string>
#include <vector>

#include "posa/core/enum_names.hpp"
#include "posa/env/normalize.hpp"
#include "posa/env/quadratic.hpp"
#include "posa/estimator/action_value.hpp"
#include "posa/estimator/preset.hpp"
#include "posa/policy/gaussian_policy.hpp"

namespace posa::estimator {

enum class CriticKind {
  kOracle,  // Q = the true reward r(s, a)
  kFitted,  // the wide & deep critic fitted on independent samples of the policy
  kWrong,   // a deliberately misspecified quadratic (wrong Hessian, target and scale)
};
CriticKind parse_critic_kind(const std::string& name);  // oracle, fitted, wrong
const char* critic_kind_name(CriticKind k);
std::span<const NamedValue<CriticKind>> all_names(CriticKind);

struct VarianceConfig {
  std::vector<Preset> estimators{Preset::kPpo, Preset::kGadb, Preset::kAdfb, Preset::kAsdg};
  CriticKind critic = CriticKind::kOracle;
  int repeats = 1000;  // independent action draws (gradient estimates) per estimator
  int batch = 64;      // fixed states; one action each per draw
  std::uint64_t seed = 1;
  std::optional<Subspaces> subspaces;  // override for every estimator (unset: each preset's own)
  // The fitted critic: samples drawn from the policy on fresh states.
  int fit_samples = 16384;
  int fit_epochs = 30;
  // The units of the fitted and wrong critics' action input: in policy
  // units each is read as Q_z(s, (a - mu(s)) / sigma) (PolicyUnitsActionValue,
  // the fitted one fitted on z); the oracle is the true Q in either.
  ActionUnits action_units = ActionUnits::kRaw;
  // Drops the stein estimators' L_cv term: a deliberately biased variant,
  // to show that the instrument detects a bias when there is one.
  bool omit_stein_correction = false;
  // Policy to measure (fresh if null) and the normaliser its observations
  // pass through (none if null).
  const policy::GaussianPolicy* policy = nullptr;
  const env::ObsNormalizer* obs_normalizer = nullptr;
};

struct EstimatorVariance {
  std::string name;
  int subspaces = 1;
  std::string partition;
  std::string baseline, covariance;
  double bias_rel = 0.0;          // ||mean(g_hat) - g_true|| / ||g_true||
  double bias_se = 0.0;           // its standard error: sqrt(tr Cov(g_hat) / R) / ||g_true||
  double var_rel = 0.0;           // E||g_hat - g_true||^2 / ||g_true||^2
  double var_ratio_to_ppo = 0.0;  // NaN when ppo is not measured
  double grad_norm = 0.0;         // ||g_true||
};

struct VarianceReport {
  std::string env;
  std::string critic;
  std::vector<EstimatorVariance> estimators;
};

// Runs the measurement on the quadratic task `task` (an Error for anything
// but a quadratic task); env_id is only reported.
VarianceReport measure_variance(const std::string& env_id, const env::QuadraticTask& task,
                                const VarianceConfig& config);

}  // namespace posa::estimator
