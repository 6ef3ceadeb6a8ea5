// `posa eval --run DIR`: episodes of the saved policy on a fresh environment
// (observation statistics frozen as saved), with return statistics.

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "posa/algo/evaluate.hpp"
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
  bool best = false;
  std::uint64_t seed = 12345;
};

int run_eval(const EvalOptions& opt) {
  const std::filesystem::path dir(opt.run);
  algo::SavedPolicy saved = opt.best ? algo::read_best_policy(dir) : algo::read_policy(dir);
  const algo::RunSpec& cfg = saved.spec;
  auto task = algo::make_task(cfg);
  const algo::Evaluation e =
      algo::evaluate_policy(saved, *task, opt.episodes, opt.deterministic, opt.seed);
  if (opt.json) {
    nlohmann::json j{{"run", opt.run},
                     {"env", cfg.env},
                     {"episodes", opt.episodes},
                     {"deterministic", opt.deterministic},
                     {"mean", e.mean},
                     {"std", e.std},
                     {"min", e.min},
                     {"max", e.max},
                     {"returns", e.returns},
                     {"lengths", e.lengths},
                     {"iteration", saved.iteration},
                     {"total_steps", saved.total_steps}};
    std::printf("%s\n", j.dump(2).c_str());
  } else {
    std::printf("%s after %ld steps, %d %s episodes: mean %.2f  std %.2f  min %.2f  max %.2f\n",
                cfg.env.c_str(), saved.total_steps, opt.episodes,
                opt.deterministic ? "deterministic" : "stochastic", e.mean, e.std, e.min, e.max);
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
  sub->add_flag("--best", opt->best, "The best evaluated policy (best.posa) instead of the last");
  sub->add_option("--seed", opt->seed, "Seed of the evaluation episodes")->capture_default_str();
  add_command(sub, [opt] { return run_eval(*opt); });
}

}  // namespace posa::cli
