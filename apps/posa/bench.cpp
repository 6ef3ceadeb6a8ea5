// `posa bench [--json] [--env ID]`: throughput of the physics and of the
// batched environments, beside the physical limit (the raw simulator).

#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/env/mujoco/locomotion.hpp"
#include "posa/env/registry.hpp"
#include "posa/env/vec_env.hpp"

namespace posa::cli {
namespace {

using Clock = std::chrono::steady_clock;

struct BenchOptions {
  bool json = false;
  std::vector<std::string> envs;
  double seconds = 1.0;
  int num_envs = 16;
  int train_iterations = 3;
};

double elapsed(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

// Environment steps per second that `mj_step` alone reaches on one thread
// (simulator steps / frame skip), under random controls, restarting the
// robot when it falls so that the state distribution stays realistic.
double raw_env_sps(const std::string& id, double seconds) {
  auto made = env::make_env(id);
  auto* task = dynamic_cast<env::LocomotionEnv*>(made.get());
  if (task == nullptr) return 0.0;
  Rng rng(7);
  std::vector<double> obs(static_cast<size_t>(task->obs_dim()));
  task->reset(rng.next_u64(), obs);
  const mjModel* m = task->model();
  mjData* d = task->data();
  long env_steps = 0;
  const auto start = Clock::now();
  while (true) {
    for (int batch = 0; batch < 100; ++batch) {
      for (int j = 0; j < m->nu; ++j)
        d->ctrl[j] = rng.uniform(task->action_low()[j], task->action_high()[j]);
      for (int s = 0; s < task->frame_skip(); ++s) mj_step(m, d);
      ++env_steps;
      if (!task->is_healthy() || env_steps % 1000 == 0) task->reset(rng.next_u64(), obs);
    }
    if (elapsed(start) >= seconds) break;
  }
  return static_cast<double>(env_steps) / elapsed(start);
}

double vecenv_sps(const std::string& id, int num_envs, int threads, double seconds) {
  env::VecEnv venv(env::env_factory(id), num_envs, threads, 11);
  venv.reset();
  Rng rng(3);
  constexpr int kActionSets = 8;
  std::vector<Matrix> actions;
  for (int k = 0; k < kActionSets; ++k) {
    Matrix a(venv.act_dim(), num_envs);
    for (Index c = 0; c < a.cols(); ++c)
      for (Index r = 0; r < a.rows(); ++r)
        a(r, c) = static_cast<Scalar>(
            rng.uniform(venv.env(0).action_low()[r], venv.env(0).action_high()[r]));
    actions.push_back(a);
  }
  long steps = 0;
  const auto start = Clock::now();
  for (int k = 0;; ++k) {
    venv.step(actions[static_cast<size_t>(k % kActionSets)]);
    steps += num_envs;
    if (k % 16 == 15 && elapsed(start) >= seconds) break;
  }
  return static_cast<double>(steps) / elapsed(start);
}

// End-to-end training throughput with the default settings (2 threads):
// rollouts, advantages, baselines and the full update (and for asdg the
// critic fit and the partition step), after one warm-up iteration.
double train_sps(const std::string& id, const std::string& estimator, int iterations) {
  algo::TrainConfig c;
  c.env = id;
  c.estimator = estimator;
  c.threads = 2;
  c.total_steps = static_cast<long>(c.steps_per_iteration) * (iterations + 1);
  algo::Trainer trainer(c);
  trainer.iterate();
  const auto start = Clock::now();
  for (int i = 0; i < iterations; ++i) trainer.iterate();
  return static_cast<double>(iterations) * c.batch_size() / elapsed(start);
}

int run_bench(const BenchOptions& opt) {
  std::vector<std::string> ids = opt.envs;
  if (ids.empty())
    ids = {"Hopper-v4", "Walker2d-v4", "HalfCheetah-v4",
           "Ant-v4",    "Humanoid-v4", "Quadratic-m40-k8"};
  for (const auto& id : ids) env::make_env(id);  // reject a bad id before measuring anything
  nlohmann::json tasks = nlohmann::json::array();
  if (!opt.json)
    std::printf("%-18s %10s %10s %10s %10s %9s %10s %9s %10s %9s\n", "env", "raw_1t", "raw_2t",
                "vecenv_1t", "vecenv_2t", "v2t/raw", "train_ppo", "ppo/raw", "train_asdg",
                "asdg/ppo");
  for (const auto& id : ids) {
    const double raw1 = raw_env_sps(id, opt.seconds);
    const double raw2 = 2.0 * raw1;
    const double v1 = vecenv_sps(id, opt.num_envs, 1, opt.seconds);
    const double v2 = vecenv_sps(id, opt.num_envs, 2, opt.seconds);
    const double ppo = opt.train_iterations > 0 ? train_sps(id, "ppo", opt.train_iterations) : 0.0;
    const double asdg =
        opt.train_iterations > 0 ? train_sps(id, "asdg", opt.train_iterations) : 0.0;
    nlohmann::json row{
        {"env", id}, {"num_envs", opt.num_envs}, {"vecenv_sps_1t", v1}, {"vecenv_sps_2t", v2}};
    if (ppo > 0) row["train_sps"] = {{"ppo", ppo}, {"asdg", asdg}};
    if (raw1 > 0) {
      row["raw_sps_1t"] = raw1;
      row["raw_sps_2t"] = raw2;
      row["vecenv_2t_over_raw_2t"] = v2 / raw2;
      if (ppo > 0) row["train_ppo_over_raw_2t"] = ppo / raw2;
    }
    tasks.push_back(row);
    if (!opt.json) {
      if (raw1 > 0)
        std::printf("%-18s %10.0f %10.0f %10.0f %10.0f %8.1f%% %10.0f %8.1f%% %10.0f %8.1f%%\n",
                    id.c_str(), raw1, raw2, v1, v2, 100 * v2 / raw2, ppo, 100 * ppo / raw2, asdg,
                    ppo > 0 ? 100 * asdg / ppo : 0.0);
      else
        std::printf("%-18s %10s %10s %10.0f %10.0f %9s %10.0f %9s %10.0f %8.1f%%\n", id.c_str(),
                    "-", "-", v1, v2, "-", ppo, "-", asdg, ppo > 0 ? 100 * asdg / ppo : 0.0);
      std::fflush(stdout);
    }
  }
  if (opt.json) {
    std::printf("%s\n", nlohmann::json{{"tasks", tasks}}.dump(2).c_str());
  } else {
    std::printf(
        "environment steps per second; raw = mj_step alone / frame skip (raw_2t = 2 x raw_1t); "
        "VecEnv with %d environments; train = end-to-end ppo / asdg with the default settings, 2 "
        "threads\n",
        opt.num_envs);
  }
  return 0;
}

}  // namespace

void register_bench(CLI::App& app) {
  auto opt = std::make_shared<BenchOptions>();
  CLI::App* sub = app.add_subcommand("bench", "Throughput of physics and batched environments");
  sub->add_flag("--json", opt->json, "Print JSON");
  sub->add_option("--env", opt->envs, "Limit to these environment ids");
  sub->add_option("--seconds", opt->seconds, "Measuring time per figure")
      ->check(CLI::Range(0.05, 600.0));
  sub->add_option("--envs", opt->num_envs, "Environments in the VecEnv")
      ->check(CLI::Range(1, 4096));
  sub->add_option("--train-iterations", opt->train_iterations,
                  "Timed training iterations per task (0: skip the end-to-end figure)")
      ->check(CLI::Range(0, 1000));
  add_command(sub, [opt] { return run_bench(*opt); });
}

}  // namespace posa::cli
