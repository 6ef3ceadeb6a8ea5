// `posa variance`: bias and variance of every estimator against the closed-form
// gradient of a quadratic task (docs/ESTIMATORS.md, "Verification").

#include "posa/estimator/variance.hpp"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "posa/algo/saved_policy.hpp"
#include "posa/core/error.hpp"
#include "posa/env/quadratic.hpp"
#include "posa/io/checkpoint.hpp"

namespace posa::cli {
namespace {

struct VarianceOptions {
  std::string env;
  std::vector<std::string> env_args;
  std::vector<std::string> estimators{"ppo", "gadb", "adfb", "asdg"};
  std::string critic = "oracle";
  std::string critic_action_units = "raw";
  std::string run;
  std::string subspaces;
  int repeats = 1000;
  int batch = 64;
  int fit_samples = 16384;
  int fit_epochs = 30;
  std::uint64_t seed = 1;
  bool json = false;
};

int run_variance(const VarianceOptions& opt) {
  std::optional<algo::SavedPolicy> saved;
  std::string env_id = opt.env;
  std::vector<std::string> env_args = opt.env_args;
  if (!opt.run.empty()) {
    saved = algo::read_policy(std::filesystem::path(opt.run));
    const algo::RunSpec& cfg = saved->spec;
    POSA_REQUIRE(env_id.empty() || env_id == cfg.env,
                 "--env " + env_id + " differs from the run's environment " + cfg.env);
    env_id = cfg.env;
    if (env_args.empty()) env_args = cfg.env_arg;
  }
  if (env_id.empty()) env_id = "Quadratic-m20-k4";
  POSA_REQUIRE(env_id.rfind("Quadratic-", 0) == 0,
               "posa variance needs a Quadratic-m<M>-k<K> task (its gradient is known in closed "
               "form), not " +
                   env_id);
  env::EnvArgs args;
  for (const auto& a : env_args) env::parse_env_arg(a, args);
  const env::QuadraticTask task(env::parse_quadratic(env_id, args));

  estimator::VarianceConfig vc;
  vc.estimators.clear();
  for (const auto& name : opt.estimators) vc.estimators.push_back(estimator::parse_preset(name));
  vc.critic = estimator::parse_critic_kind(opt.critic);
  vc.action_units = estimator::parse_action_units(opt.critic_action_units);
  vc.repeats = opt.repeats;
  vc.batch = opt.batch;
  vc.seed = opt.seed;
  if (!opt.subspaces.empty()) vc.subspaces = estimator::parse_subspaces(opt.subspaces);
  vc.fit_samples = opt.fit_samples;
  vc.fit_epochs = opt.fit_epochs;
  if (saved) {
    vc.policy = &saved->policy;
    if (saved->spec.normalize_obs) vc.obs_normalizer = &saved->obs_norm;
  }
  const estimator::VarianceReport rep = estimator::measure_variance(env_id, task, vc);

  if (opt.json) {
    nlohmann::json j;
    j["env"] = rep.env;
    j["critic"] = rep.critic;
    j["repeats"] = opt.repeats;
    j["batch"] = opt.batch;
    j["seed"] = opt.seed;
    j["estimators"] = nlohmann::json::array();
    for (const auto& e : rep.estimators) {
      nlohmann::json x;
      x["name"] = e.name;
      x["subspaces"] = e.subspaces;
      x["partition"] = e.partition;
      x["baseline"] = e.baseline;
      x["covariance"] = e.covariance;
      x["bias_rel"] = e.bias_rel;
      x["bias_se"] = e.bias_se;
      x["var_rel"] = e.var_rel;
      if (std::isfinite(e.var_ratio_to_ppo)) {
        x["var_ratio_to_ppo"] = e.var_ratio_to_ppo;
      } else {
        x["var_ratio_to_ppo"] = nullptr;
      }
      x["grad_norm"] = e.grad_norm;
      j["estimators"].push_back(x);
    }
    std::printf("%s\n", j.dump(2).c_str());
    return 0;
  }
  std::printf("%s, critic %s, %d states, %d draws per estimator\n", rep.env.c_str(),
              rep.critic.c_str(), opt.batch, opt.repeats);
  std::printf("%-8s %4s %-6s %-6s %10s %10s %12s %12s\n", "name", "K", "base", "cov", "bias_rel",
              "bias_se", "var_rel", "var/ppo");
  for (const auto& e : rep.estimators) {
    std::printf("%-8s %4d %-6s %-6s %10.4f %10.4f %12.5g %12.4g\n", e.name.c_str(), e.subspaces,
                e.baseline.c_str(), e.covariance.c_str(), e.bias_rel, e.bias_se, e.var_rel,
                e.var_ratio_to_ppo);
  }
  return 0;
}

}  // namespace

void register_variance(CLI::App& app) {
  auto opt = std::make_shared<VarianceOptions>();
  CLI::App* sub =
      app.add_subcommand("variance", "Bias and variance of the estimators on a quadratic task");
  sub->add_option("--env", opt->env, "Quadratic task id (default Quadratic-m20-k4, or the run's)");
  sub->add_option("--env-arg", opt->env_args, "Task option key=value (repeatable)");
  sub->add_option("--estimators", opt->estimators, "Comma-separated presets")
      ->delimiter(',')
      ->check(CLI::IsMember({"ppo", "gadb", "adfb", "asdg"}))
      ->capture_default_str();
  sub->add_option("--critic", opt->critic,
                  "oracle (true reward), fitted (wide & deep on samples) or wrong")
      ->check(CLI::IsMember({"oracle", "fitted", "wrong"}))
      ->capture_default_str();
  sub->add_option("--critic-action-units", opt->critic_action_units,
                  "raw, or policy: the fitted and wrong critics read (a - mu(s)) / sigma")
      ->check(CLI::IsMember({"raw", "policy"}))
      ->capture_default_str();
  sub->add_option("--run", opt->run, "Measure the policy of this run (default: a fresh policy)");
  sub->add_option("--subspaces", opt->subspaces,
                  "K, auto or true for every estimator (default: each preset's)");
  sub->add_option("--repeats", opt->repeats, "Gradient estimates per estimator")
      ->check(CLI::Range(2, 10000000))
      ->capture_default_str();
  sub->add_option("--batch", opt->batch, "Fixed states (one action each per estimate)")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  sub->add_option("--fit-samples", opt->fit_samples, "Samples the fitted critic learns from")
      ->check(CLI::Range(64, 100000000))
      ->capture_default_str();
  sub->add_option("--fit-epochs", opt->fit_epochs, "Epochs of the fitted critic")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  sub->add_option("--seed", opt->seed, "Seed of states, policy and draws")->capture_default_str();
  sub->add_flag("--json", opt->json, "Print JSON");
  add_command(sub, [opt] { return run_variance(*opt); });
}

}  // namespace posa::cli
