// `posa variance`: bias and variance of every estimator against the closed-form
// gradient of a quadratic task (docs/ESTIMATORS.md, "Verification"), and with
// --decompose the split of the single-sample gradient's variance into its
// state, action and trajectory terms on any task (algo/variance_decomposition.hpp).

#include "posa/estimator/variance.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>

#include "commands.hpp"
#include "posa/algo/saved_policy.hpp"
#include "posa/algo/variance_decomposition.hpp"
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
  std::string checkpoint;
  std::string subspaces;
  int repeats = 1000;
  int batch = 64;
  int fit_samples = 16384;
  int fit_epochs = 30;
  std::uint64_t seed = 1;
  bool json = false;
  // --decompose
  bool decompose = false;
  int states = 256;
  int actions = 8;
  int continuations = 4;
  int horizon = 0;
  int threads = 2;
  int bootstrap = 1000;
  int oracle_blocks = algo::DecompositionConfig{}.oracle_blocks;
  std::optional<bool> shrink_blocks;
  // Which flags were given (the two modes take different ones).
  std::vector<std::string> given;
};

// The flags only one of the modes takes.
const std::vector<std::string> kBiasOnly{"--critic", "--critic-action-units", "--repeats",
                                         "--batch"};
const std::vector<std::string> kDecomposeOnly{
    "--states",    "--actions", "--continuations",        "--horizon",
    "--bootstrap", "--threads", "--critic-shrink-blocks", "--oracle-blocks"};

void check_mode_flags(const VarianceOptions& opt) {
  const auto& wrong = opt.decompose ? kBiasOnly : kDecomposeOnly;
  for (const auto& flag : wrong)
    POSA_REQUIRE(std::find(opt.given.begin(), opt.given.end(), flag) == opt.given.end(),
                 flag + (opt.decompose ? " applies to the bias mode only, not with --decompose"
                                       : " applies only with --decompose"));
  POSA_REQUIRE(opt.run.empty() || opt.checkpoint.empty(),
               "--run and --checkpoint both name a policy: give one");
}

// The checkpoint of --run DIR or --checkpoint FILE.
io::Checkpoint read_checkpoint(const VarianceOptions& opt) {
  if (!opt.checkpoint.empty()) {
    POSA_REQUIRE(std::filesystem::is_regular_file(opt.checkpoint),
                 "--checkpoint " + opt.checkpoint + ": no such file");
    return io::Checkpoint::read(opt.checkpoint);
  }
  const auto path = std::filesystem::path(opt.run) / "checkpoint.posa";
  POSA_REQUIRE(std::filesystem::exists(path), "--run " + opt.run + ": no checkpoint.posa there");
  return io::Checkpoint::read(path);
}

algo::DecompositionSubject decomposition_subject(const VarianceOptions& opt) {
  if (!opt.run.empty() || !opt.checkpoint.empty()) {
    const std::string source = opt.checkpoint.empty() ? opt.run : opt.checkpoint;
    algo::DecompositionSubject s = algo::checkpoint_subject(read_checkpoint(opt), source);
    const algo::RunSpec& spec = s.trainer->spec();
    POSA_REQUIRE(opt.env.empty() || opt.env == spec.env,
                 "--env " + opt.env + " differs from the run's environment " + spec.env);
    POSA_REQUIRE(opt.env_args.empty() || opt.env_args == spec.env_arg,
                 "--env-arg differs from the run's task options");
    return s;
  }
  algo::RunSpec spec;
  if (!opt.env.empty()) spec.env = opt.env;
  spec.env_arg = opt.env_args;
  spec.seed = opt.seed;
  return algo::fresh_subject(spec);
}

nlohmann::json interval_json(const algo::Interval& v) {
  auto num = [](double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(); };
  return {{"value", num(v.value)}, {"lo", num(v.lo)}, {"hi", num(v.hi)}};
}

void print_decomposition_json(const algo::DecompositionReport& r) {
  nlohmann::json j;
  j["env"] = r.env;
  j["policy"] = r.source;
  j["iteration"] = r.iteration;
  j["total_steps"] = r.total_steps;
  j["gamma"] = r.gamma;
  j["gae_lambda"] = r.lambda;
  j["horizon"] = r.horizon;
  j["trace_weight_at_horizon"] = r.trace_weight;
  j["states"] = r.states;
  j["actions"] = r.actions;
  j["continuations"] = r.continuations;
  j["bootstrap"] = r.bootstrap;
  j["batch_size"] = r.batch_size;
  j["advantage_mean"] = r.adv_mean;
  j["advantage_std"] = r.adv_std;
  j["reference_steps"] = r.reference_steps;
  j["critic"] = r.critic;
  j["baseline_scale"] = r.baseline_scale;
  j["env_steps"] = r.env_steps;
  j["seconds"] = r.seconds;
  j["threads"] = r.threads;
  j["seed"] = r.seed;
  j["estimators"] = nlohmann::json::array();
  for (const auto& e : r.estimators) {
    nlohmann::json x;
    x["name"] = e.name;
    x["baseline"] = e.baseline;
    x["critic"] = e.critic;
    x["subspaces"] = e.subspaces;
    x["partition"] = e.partition;
    x["partition_source"] = e.partition_source;
    if (!e.block_scales.empty()) x["block_scales"] = e.block_scales;
    x["total"] = interval_json(e.total);
    x["state"] = interval_json(e.state);
    x["action"] = interval_json(e.action);
    x["trajectory"] = interval_json(e.trajectory);
    x["state_share"] = interval_json(e.state_share);
    x["action_share"] = interval_json(e.action_share);
    x["trajectory_share"] = interval_json(e.trajectory_share);
    x["total_ratio_to_ppo"] = interval_json(e.total_ratio_to_ppo);
    x["action_ratio_to_ppo"] = interval_json(e.action_ratio_to_ppo);
    x["oracle_v"] = {{"action", interval_json(e.oracle_v_action)},
                     {"total", interval_json(e.oracle_v_total)},
                     {"removed_share", interval_json(e.oracle_v_removed_share)}};
    if (e.oracle >= 0) {
      x["oracle_blocks"] = e.oracle;
      x["ceiling_reached"] = interval_json(e.ceiling_reached);
    }
    x["batch_total"] = e.batch_total;
    j["estimators"].push_back(x);
  }
  j["oracle_env_steps"] = r.oracle_env_steps;
  j["oracle_blocks"] = nlohmann::json::array();
  for (const auto& b : r.oracle_blocks)
    j["oracle_blocks"].push_back({{"name", b.name},
                                  {"partition", b.partition},
                                  {"blocks", b.blocks},
                                  {"sampled", b.sampled},
                                  {"action", interval_json(b.action)},
                                  {"total", interval_json(b.total)},
                                  {"removed_share", interval_json(b.removed_share)},
                                  {"beyond_v_share", interval_json(b.beyond_v_share)}});
  std::printf("%s\n", j.dump(2).c_str());
}

std::string with_interval(const algo::Interval& v, const char* format) {
  char buf[128];
  if (!std::isfinite(v.value)) return "-";
  std::string f = std::string(format) + " [" + format + ", " + format + "]";
  std::snprintf(buf, sizeof buf, f.c_str(), v.value, v.lo, v.hi);
  return buf;
}

std::string percent(const algo::Interval& v) {
  return with_interval({100 * v.value, 100 * v.lo, 100 * v.hi}, "%.0f");
}

// The oracle per-block baselines and how much of each ceiling the presets'
// fitted baselines reach.
void print_oracle_blocks(const algo::DecompositionReport& r) {
  if (r.oracle_blocks.empty()) return;
  std::printf(
      "\nwith the oracle per-block baseline (b_k = E_ak[Q], from continuations redrawing block k; "
      "%ld environment steps):\n",
      r.oracle_env_steps);
  std::printf("%-6s %3s %7s %-30s %-15s %-15s %s\n", "oracle", "K", "sampled", "total", "removed %",
              "beyond V %", "partition");
  for (const auto& b : r.oracle_blocks)
    std::printf("%-6s %3d %7d %-30s %-15s %-15s %s\n", b.name.c_str(), b.blocks, b.sampled,
                with_interval(b.total, "%.4g").c_str(), percent(b.removed_share).c_str(),
                percent(b.beyond_v_share).c_str(), b.partition.c_str());
  for (const auto& e : r.estimators)
    if (e.oracle >= 0)
      std::printf("%s reaches %s %% of the ceiling of its partition (oracle %s)\n", e.name.c_str(),
                  percent(e.ceiling_reached).c_str(),
                  r.oracle_blocks[static_cast<size_t>(e.oracle)].name.c_str());
}

void print_decomposition_table(const algo::DecompositionReport& r) {
  std::printf("%s, policy %s (iteration %ld, %ld steps)\n", r.env.c_str(), r.source.c_str(),
              r.iteration, r.total_steps);
  std::printf(
      "%d states x %d actions x %d continuations, horizon L = %d ((gamma lambda)^L = %.3g), "
      "gamma %.3g, lambda %.3g\n",
      r.states, r.actions, r.continuations, r.horizon, r.trace_weight, r.gamma, r.lambda);
  std::printf("advantages: raw mean %.4g, std %.4g over a reference batch of %ld steps; critic %s",
              r.adv_mean, r.adv_std, r.reference_steps, r.critic.c_str());
  if (r.critic != "none") {
    const bool per_block = std::any_of(r.estimators.begin(), r.estimators.end(),
                                       [](const auto& e) { return !e.block_scales.empty(); });
    if (!per_block) {
      std::printf(" (baselines from %.3g Q)", r.baseline_scale);
    } else {
      std::printf(" (one c per block; see --json)");
    }
  }
  std::printf(
      "\n%ld environment steps in %.1f s on %d threads; 95%% bootstrap intervals over "
      "states (%d resamples)\n\n",
      r.env_steps, r.seconds, r.threads, r.bootstrap);
  std::printf("per-sample trace of Var[g]; shares in %% of the total\n");
  std::printf("%-6s %-5s %3s %-8s %-30s %-15s %-15s %-15s %-20s %-20s %10s\n", "name", "base", "K",
              "blocks", "total", "state %", "action %", "traj %", "total/ppo", "action/ppo",
              "batch");
  for (const auto& e : r.estimators) {
    std::printf("%-6s %-5s %3d %-8s %-30s %-15s %-15s %-15s %-20s %-20s %10.4g\n", e.name.c_str(),
                e.baseline.c_str(), e.subspaces, e.partition_source.c_str(),
                with_interval(e.total, "%.4g").c_str(), percent(e.state_share).c_str(),
                percent(e.action_share).c_str(), percent(e.trajectory_share).c_str(),
                with_interval(e.total_ratio_to_ppo, "%.3f").c_str(),
                with_interval(e.action_ratio_to_ppo, "%.3f").c_str(), e.batch_total);
  }
  std::printf(
      "\nbatch: the total / %ld (the run's batch), the variance of one batch's mean gradient if "
      "its samples were independent\n",
      r.batch_size);
  std::printf(
      "\nwith the oracle state baseline (an exact value network, V(s) = E[A | s] from the other "
      "actions at each state):\n");
  std::printf("%-6s %-30s %-30s %-15s\n", "name", "action", "total", "removed %");
  for (const auto& e : r.estimators)
    std::printf("%-6s %-30s %-30s %-15s\n", e.name.c_str(),
                with_interval(e.oracle_v_action, "%.4g").c_str(),
                with_interval(e.oracle_v_total, "%.4g").c_str(),
                percent(e.oracle_v_removed_share).c_str());
  print_oracle_blocks(r);
  for (const auto& e : r.estimators)
    std::printf("%s partition (%s): %s\n", e.name.c_str(), e.partition_source.c_str(),
                e.partition.c_str());
}

int run_decomposition(const VarianceOptions& opt) {
  algo::DecompositionConfig c;
  c.estimators.clear();
  for (const auto& name : opt.estimators) c.estimators.push_back(estimator::parse_preset(name));
  c.states = opt.states;
  c.actions = opt.actions;
  c.continuations = opt.continuations;
  c.horizon = opt.horizon;
  c.bootstrap = opt.bootstrap;
  c.seed = opt.seed;
  c.threads = opt.threads;
  if (!opt.subspaces.empty()) c.subspaces = estimator::parse_subspaces(opt.subspaces);
  c.reference_steps = opt.fit_samples;
  c.fit_epochs = opt.fit_epochs;
  c.shrink_blocks = opt.shrink_blocks;
  c.oracle_blocks = opt.oracle_blocks;
  const algo::DecompositionSubject subject = decomposition_subject(opt);
  const algo::DecompositionReport rep = algo::decompose_variance(subject, c);
  if (opt.json) {
    print_decomposition_json(rep);
  } else {
    print_decomposition_table(rep);
  }
  return 0;
}

int run_variance(const VarianceOptions& opt) {
  check_mode_flags(opt);
  if (opt.decompose) return run_decomposition(opt);
  std::optional<algo::SavedPolicy> saved;
  std::string env_id = opt.env;
  std::vector<std::string> env_args = opt.env_args;
  if (!opt.run.empty() || !opt.checkpoint.empty()) {
    saved = algo::read_policy(read_checkpoint(opt));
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
  CLI::App* sub = app.add_subcommand(
      "variance",
      "Bias and variance of the estimators on a quadratic task, or (--decompose) "
      "the state/action/trajectory split of their variance on any task");
  sub->add_option("--env", opt->env,
                  "Task id (default: the run's; else Quadratic-m20-k4, or Hopper-v4 with "
                  "--decompose)");
  sub->add_option("--env-arg", opt->env_args, "Task option key=value (repeatable)");
  sub->add_option("--estimators", opt->estimators, "Comma-separated presets")
      ->delimiter(',')
      ->check(CLI::IsMember({"ppo", "gadb", "adfb", "asdg"}))
      ->capture_default_str();
  sub->add_option("--critic", opt->critic,
                  "oracle (true reward), fitted (wide & deep on samples) or wrong")
      ->check(CLI::IsMember({"oracle", "fitted", "wrong"}))
      ->capture_default_str();
  sub->add_flag("--decompose", opt->decompose,
                "Split the single-sample gradient's variance into state, action and trajectory "
                "terms, on any task");
  sub->add_option("--critic-action-units", opt->critic_action_units,
                  "raw, or policy: the fitted and wrong critics read (a - mu(s)) / sigma")
      ->check(CLI::IsMember({"raw", "policy"}))
      ->capture_default_str();
  sub->add_option(
      "--critic-shrink-blocks", opt->shrink_blocks,
      "--decompose: true, each block's baselines from its own c (fitted on reference "
      "samples the critic did not see, or the run's); false, one c (default: the run's)");
  sub->add_option("--run", opt->run, "Measure the policy of this run (default: a fresh policy)");
  sub->add_option("--checkpoint", opt->checkpoint,
                  "Measure the policy of this checkpoint file (e.g. a run's snapshot)");
  sub->add_option("--subspaces", opt->subspaces,
                  "K, auto or true for every estimator (default: each preset's)");
  sub->add_option("--repeats", opt->repeats, "Gradient estimates per estimator")
      ->check(CLI::Range(2, 10000000))
      ->capture_default_str();
  sub->add_option("--batch", opt->batch, "Fixed states (one action each per estimate)")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  sub->add_option("--fit-samples", opt->fit_samples,
                  "Samples the fitted critic learns from (--decompose: the reference batch)")
      ->check(CLI::Range(64, 100000000))
      ->capture_default_str();
  sub->add_option("--fit-epochs", opt->fit_epochs, "Epochs of the fitted critic")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  sub->add_option("--seed", opt->seed, "Seed of states, policy and draws")->capture_default_str();
  sub->add_option("--states", opt->states, "--decompose: states S from the policy's visitation")
      ->check(CLI::Range(2, 1000000))
      ->capture_default_str();
  sub->add_option("--actions", opt->actions, "--decompose: actions A per state")
      ->check(CLI::Range(2, 10000))
      ->capture_default_str();
  sub->add_option("--continuations", opt->continuations,
                  "--decompose: continuations T per state and action")
      ->check(CLI::Range(2, 10000))
      ->capture_default_str();
  sub->add_option("--horizon", opt->horizon,
                  "--decompose: steps L of a continuation (0: the smallest with (gamma "
                  "lambda)^L < 0.01)")
      ->check(CLI::Range(0, 1000000))
      ->capture_default_str();
  sub->add_option("--bootstrap", opt->bootstrap, "--decompose: bootstrap resamples of the states")
      ->check(CLI::Range(2, 1000000))
      ->capture_default_str();
  sub->add_option("--threads", opt->threads, "--decompose: threads")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  sub->add_option("--oracle-blocks", opt->oracle_blocks,
                  "--decompose: most blocks redrawn per action for the oracle per-block "
                  "baselines (2 continuations each; 0: none)")
      ->check(CLI::Range(0, 100000))
      ->capture_default_str();
  sub->add_flag("--json", opt->json, "Print JSON");
  add_command(sub, [opt, sub] {
    opt->given.clear();
    for (const CLI::Option* o : sub->get_options())
      if (o->count() > 0 && !o->get_lnames().empty())
        opt->given.push_back("--" + o->get_lnames()[0]);
    return run_variance(*opt);
  });
}

}  // namespace posa::cli
