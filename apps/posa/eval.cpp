// `posa eval --run DIR`: episodes of the saved policy on a fresh environment
// (observation statistics frozen as saved), with return statistics.

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "posa/algo/saved_policy.hpp"
#include "posa/algo/task.hpp"
#include "posa/core/error.hpp"
#include "posa/env/registry.hpp"
#include "posa/io/checkpoint.hpp"

namespace posa::cli {
namespace {

struct EvalOptions {
  std::string run;
  int episodes = 10;
  bool deterministic = false;
  bool json = false;
  std::uint64_t seed = 12345;
};

int run_eval(const EvalOptions& opt) {
  algo::SavedPolicy saved = algo::read_policy(std::filesystem::path(opt.run));
  const algo::RunSpec& cfg = saved.spec;
  auto e = algo::make_task(cfg);
  const policy::GaussianPolicy& pi = saved.policy;
  policy::GaussianPolicy::Workspace ws;
  MatrixD obs(e->obs_dim(), 1);
  Matrix obs_f, action, xi;
  std::vector<double> act(static_cast<size_t>(e->act_dim()));
  Rng seeds(opt.seed, 0xE0), noise(opt.seed, 0xE1);
  std::vector<double> returns;
  std::vector<int> lengths;
  for (int ep = 0; ep < opt.episodes; ++ep) {
    e->reset(seeds.next_u64(), {obs.data(), static_cast<size_t>(obs.size())});
    double ret = 0.0;
    int len = 0;
    for (;;) {
      saved.observe(obs, obs_f);
      if (opt.deterministic) {
        action = pi.mean(obs_f, ws);
      } else {
        pi.sample(obs_f, noise, action, xi, ws);
      }
      for (size_t j = 0; j < act.size(); ++j) act[j] = action(static_cast<Index>(j), 0);
      const env::StepResult r = e->step(act, {obs.data(), static_cast<size_t>(obs.size())});
      ret += r.reward;
      ++len;
      if (r.terminated || r.truncated) break;
    }
    returns.push_back(ret);
    lengths.push_back(len);
  }
  const auto n = static_cast<double>(returns.size());
  double mean = 0, sq = 0, lo = returns.front(), hi = returns.front();
  for (double r : returns) {
    mean += r / n;
    lo = std::min(lo, r);
    hi = std::max(hi, r);
  }
  for (double r : returns) sq += (r - mean) * (r - mean) / n;
  if (opt.json) {
    nlohmann::json j{{"run", opt.run},
                     {"env", cfg.env},
                     {"episodes", opt.episodes},
                     {"deterministic", opt.deterministic},
                     {"mean", mean},
                     {"std", std::sqrt(sq)},
                     {"min", lo},
                     {"max", hi},
                     {"returns", returns},
                     {"lengths", lengths},
                     {"iteration", saved.iteration},
                     {"total_steps", saved.total_steps}};
    std::printf("%s\n", j.dump(2).c_str());
  } else {
    std::printf("%s after %ld steps, %d %s episodes: mean %.2f  std %.2f  min %.2f  max %.2f\n",
                cfg.env.c_str(), saved.total_steps, opt.episodes,
                opt.deterministic ? "deterministic" : "stochastic", mean, std::sqrt(sq), lo, hi);
  }
  return 0;
}

}  // namespace

void register_eval(CLI::App& app) {
  auto opt = std::make_shared<EvalOptions>();
  CLI::App* sub = app.add_subcommand("eval", "Evaluate a saved policy");
  sub->add_option("--run", opt->run, "Run directory (holding checkpoint.posa)")->required();
  sub->add_option("--episodes", opt->episodes, "Episodes")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  sub->add_flag("--deterministic", opt->deterministic, "Act with the policy mean");
  sub->add_flag("--json", opt->json, "Print JSON");
  sub->add_option("--seed", opt->seed, "Seed of the evaluation episodes")->capture_default_str();
  add_command(sub, [opt] { return run_eval(*opt); });
}

}  // namespace posa::cli
