// `posa bench [--json] [--env ID]`: throughput of the physics and of the
// batched environments, beside the physical limit (the raw simulator);
// with --update, the update's FLOP rates instead (bench_update.hpp).

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <thread>

#include "bench_timing.hpp"
#include "bench_update.hpp"
#include "commands.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/env/mujoco/locomotion.hpp"
#include "posa/env/plugin.hpp"
#include "posa/env/registry.hpp"
#include "posa/env/vec_env.hpp"

namespace posa::cli {
namespace {

using Clock = BenchClock;

struct BenchOptions {
  bool json = false;
  std::vector<std::string> envs;
  std::vector<std::string> plugins;
  double seconds = 1.0;
  int num_envs = 16;
  int train_iterations = 5;
  std::string train_config;  // settings of the end-to-end runs (default: posa's)
  int train_threads = 2;
  bool update = false;
  bool large = false;
  UpdateBenchOptions update_grid;
};

// The tasks of --large: a thousand action dims each.
const std::vector<std::string> kLargeTasks = {"PointMass-n500", "Quadratic-m1000-k200"};

// The machines posa is benchmarked on share their cores: the speed of a
// core drifts by tens of percent within seconds. A ratio of two rates is
// only meaningful when both were measured at the same time, so every
// figure is measured in short windows interleaved with the raw physics,
// and the median over the rounds is reported.
constexpr double kWindowSeconds = 0.1;

// Environment steps per second that `mj_step` alone reaches on one thread
// (simulator steps / frame skip), under random controls, restarting the
// robot when it falls so that the state distribution stays realistic.
class RawPhysics {
 public:
  explicit RawPhysics(const std::string& id) : env_(env::make_env(id)), rng_(7) {
    task_ = dynamic_cast<env::LocomotionEnv*>(env_.get());
    if (task_ == nullptr) return;
    obs_.resize(static_cast<size_t>(task_->obs_dim()));
    task_->reset(rng_.next_u64(), obs_);
  }
  [[nodiscard]] bool available() const { return task_ != nullptr; }

  double measure(double seconds) {
    const mjModel* m = task_->model();
    mjData* d = task_->data();
    long env_steps = 0;
    const auto start = Clock::now();
    do {
      for (int batch = 0; batch < 50; ++batch) {
        for (int j = 0; j < m->nu; ++j)
          d->ctrl[j] = rng_.uniform(task_->action_low()[j], task_->action_high()[j]);
        for (int s = 0; s < task_->frame_skip(); ++s) mj_step(m, d);
        ++env_steps;
        if (!task_->is_healthy() || ++since_reset_ >= 1000) {
          task_->reset(rng_.next_u64(), obs_);
          since_reset_ = 0;
        }
      }
    } while (elapsed(start) < seconds);
    return static_cast<double>(env_steps) / elapsed(start);
  }

 private:
  std::unique_ptr<env::Env> env_;
  env::LocomotionEnv* task_ = nullptr;
  Rng rng_;
  std::vector<double> obs_;
  int since_reset_ = 0;
};

// A VecEnv stepped with a fixed cycle of random action batches.
class VecEnvStepper {
 public:
  VecEnvStepper(const std::string& id, int num_envs, int threads)
      : venv_(env::env_factory(id), num_envs, threads, 11) {
    venv_.reset();
    Rng rng(3);
    for (int k = 0; k < 8; ++k) {
      Matrix a(venv_.act_dim(), num_envs);
      for (Index c = 0; c < a.cols(); ++c)
        for (Index r = 0; r < a.rows(); ++r)
          a(r, c) = static_cast<Scalar>(
              rng.uniform(venv_.env(0).action_low()[r], venv_.env(0).action_high()[r]));
      actions_.push_back(a);
    }
  }

  double measure(double seconds) {
    long steps = 0;
    const auto start = Clock::now();
    do {
      for (int k = 0; k < 8; ++k) {
        venv_.step(actions_[next_++ % actions_.size()]);
        steps += venv_.num_envs();
      }
    } while (elapsed(start) < seconds);
    return static_cast<double>(steps) / elapsed(start);
  }

 private:
  env::VecEnv venv_;
  std::vector<Matrix> actions_;
  size_t next_ = 0;
};

// End-to-end training (default: posa's settings, 2 threads): rollouts,
// advantages, baselines and the full update (and for asdg the critic fit
// and the partition step). The first iteration is a warm-up, and so are a
// learned partition's iterations before it forms (K = 1, the partition's
// own warm-up): the figures are those of the run the method is for.
class TrainingRun {
 public:
  TrainingRun(const std::string& id, const std::string& estimator, const BenchOptions& opt) {
    const int iterations = opt.train_iterations;
    algo::RunSpec c;
    if (!opt.train_config.empty()) apply_settings_file(c, opt.train_config);
    c.env = id;
    c.estimator = estimator::parse_preset(estimator);
    c.threads = opt.train_threads;
    const bool learned = c.estimator == estimator::Preset::kAsdg;
    const int settle = learned ? c.partition_warmup + c.partition_patience : 0;
    c.steps = static_cast<long>(c.steps_per_iteration) * (iterations + 1 + settle);
    batch_ = c.batch_size();
    trainer_ = std::make_unique<algo::Trainer>(c);
    trainer_->iterate();
    for (int i = 0; i < settle && trainer_->policy().partition().num_blocks() == 1; ++i)
      trainer_->iterate();
  }
  // Steps per second of one timed iteration.
  double iterate() {
    const auto start = Clock::now();
    times_.push_back(trainer_->iterate().times);
    return static_cast<double>(batch_) / elapsed(start);
  }
  [[nodiscard]] int steps_per_env() const { return trainer_->spec().steps_per_env(); }

  // Median milliseconds per iteration of each phase.
  [[nodiscard]] nlohmann::ordered_json phases_ms() const {
    const auto med = [&](double algo::PhaseTimes::*field) {
      std::vector<double> v;
      for (const auto& t : times_) v.push_back(1e3 * (t.*field));
      return median(v);
    };
    return {{"inference", med(&algo::PhaseTimes::inference)},
            {"env_step", med(&algo::PhaseTimes::env_step)},
            {"advantages", med(&algo::PhaseTimes::advantages)},
            {"update", med(&algo::PhaseTimes::update)},
            {"policy_update", med(&algo::PhaseTimes::policy_update)},
            {"value_update", med(&algo::PhaseTimes::value_update)},
            {"critic_fit", med(&algo::PhaseTimes::critic_fit)},
            {"partition", med(&algo::PhaseTimes::partition)}};
  }

 private:
  std::unique_ptr<algo::Trainer> trainer_;
  int batch_ = 0;
  std::vector<algo::PhaseTimes> times_;
};

struct TaskFigures {
  double raw1 = 0, v1 = 0, v2 = 0, v2_over_raw2 = 0;
  double raw2_concurrent = 0;  // two threads running raw physics at the same time
  double ppo = 0, asdg = 0, ppo_over_raw2 = 0, asdg_over_ppo = 0;
  nlohmann::ordered_json phases;  // per estimator, ms per iteration
  int steps_per_env = 0;
};

TaskFigures measure_task(const std::string& id, const BenchOptions& opt) {
  TaskFigures f;
  RawPhysics raw(id);
  VecEnvStepper one(id, opt.num_envs, 1);
  VecEnvStepper two(id, opt.num_envs, 2);
  const int rounds = std::max(3, static_cast<int>(std::lround(opt.seconds / kWindowSeconds)));
  std::vector<double> raws, v1s, v2s, ratios, concurrent;
  RawPhysics raw_b(id);  // the second thread's own simulator
  for (int r = 0; r < rounds; ++r) {
    const double raw1 = raw.available() ? raw.measure(kWindowSeconds) : 0.0;
    if (raw.available()) {
      double other = 0;
      std::thread t([&] { other = raw_b.measure(kWindowSeconds); });
      const double mine = raw.measure(kWindowSeconds);
      t.join();
      concurrent.push_back(mine + other);
    }
    v1s.push_back(one.measure(kWindowSeconds));
    v2s.push_back(two.measure(kWindowSeconds));
    if (raw.available()) {
      raws.push_back(raw1);
      ratios.push_back(v2s.back() / (2.0 * raw1));
    }
  }
  f.raw1 = median(raws);
  f.v1 = median(v1s);
  f.v2 = median(v2s);
  f.v2_over_raw2 = median(ratios);
  f.raw2_concurrent = median(concurrent);
  if (opt.train_iterations > 0) {
    TrainingRun ppo(id, "ppo", opt);
    TrainingRun asdg(id, "asdg", opt);
    std::vector<double> ppos, asdgs, ppo_ratios, asdg_ratios;
    for (int i = 0; i < opt.train_iterations; ++i) {
      const double raw1 = raw.available() ? raw.measure(kWindowSeconds) : 0.0;
      ppos.push_back(ppo.iterate());
      asdgs.push_back(asdg.iterate());
      if (raw.available()) ppo_ratios.push_back(ppos.back() / (opt.train_threads * raw1));
      asdg_ratios.push_back(asdgs.back() / ppos.back());
    }
    f.ppo = median(ppos);
    f.asdg = median(asdgs);
    f.ppo_over_raw2 = median(ppo_ratios);
    f.asdg_over_ppo = median(asdg_ratios);
    f.phases = {{"ppo", ppo.phases_ms()}, {"asdg", asdg.phases_ms()}};
    f.steps_per_env = ppo.steps_per_env();
  }
  return f;
}

int run_bench(const BenchOptions& opt) {
  env::load_env_plugins(opt.plugins);
  if (opt.update) {
    UpdateBenchOptions u = opt.update_grid;
    u.json = opt.json;
    if (!opt.envs.empty()) u.env = opt.envs.front();
    env::make_env(u.env);  // reject a bad id before measuring anything
    return run_update_bench(u);
  }
  std::vector<std::string> ids = opt.envs;
  if (opt.large) ids.insert(ids.end(), kLargeTasks.begin(), kLargeTasks.end());
  if (ids.empty())
    ids = {"Hopper-v4", "Walker2d-v4", "HalfCheetah-v4",
           "Ant-v4",    "Humanoid-v4", "Quadratic-m40-k8"};
  for (const auto& id : ids) env::make_env(id);  // reject a bad id before measuring anything
  nlohmann::json tasks = nlohmann::json::array();
  std::vector<std::pair<std::string, nlohmann::ordered_json>> phase_rows;
  if (!opt.json)
    std::printf("%-18s %10s %10s %10s %10s %10s %9s %10s %9s %10s %9s\n", "env", "raw_1t", "raw_2t",
                "raw_2t_run", "vecenv_1t", "vecenv_2t", "v2t/raw", "train_ppo", "ppo/raw",
                "train_asdg", "asdg/ppo");
  for (const auto& id : ids) {
    const TaskFigures f = measure_task(id, opt);
    const bool physics = f.raw1 > 0;
    const bool trained = f.ppo > 0;
    nlohmann::json row{
        {"env", id}, {"num_envs", opt.num_envs}, {"vecenv_sps_1t", f.v1}, {"vecenv_sps_2t", f.v2}};
    if (trained) {
      row["train_sps"] = {{"ppo", f.ppo}, {"asdg", f.asdg}};
      row["train_asdg_over_ppo"] = f.asdg_over_ppo;
      row["phases_ms"] = f.phases;
      row["steps_per_env"] = f.steps_per_env;
      phase_rows.emplace_back(id, f.phases);
    }
    if (physics) {
      row["raw_sps_1t"] = f.raw1;
      row["raw_sps_2t"] = 2.0 * f.raw1;
      row["raw_sps_2t_concurrent"] = f.raw2_concurrent;
      row["vecenv_2t_over_raw_2t"] = f.v2_over_raw2;
      // Against the raw rate of as many threads as the training ran.
      if (trained) {
        std::string key = "train_ppo_over_raw_";  // (two steps: a GCC 12 false warning)
        key += std::to_string(opt.train_threads);
        row[key + "t"] = f.ppo_over_raw2;
      }
    }
    tasks.push_back(row);
    if (!opt.json) {
      if (physics)
        std::printf(
            "%-18s %10.0f %10.0f %10.0f %10.0f %10.0f %8.1f%% %10.0f %8.1f%% %10.0f %8.1f%%\n",
            id.c_str(), f.raw1, 2.0 * f.raw1, f.raw2_concurrent, f.v1, f.v2, 100 * f.v2_over_raw2,
            f.ppo, 100 * f.ppo_over_raw2, f.asdg, 100 * f.asdg_over_ppo);
      else
        std::printf("%-18s %10s %10s %10s %10.0f %10.0f %9s %10.0f %9s %10.0f %8.1f%%\n",
                    id.c_str(), "-", "-", "-", f.v1, f.v2, "-", f.ppo, "-", f.asdg,
                    100 * f.asdg_over_ppo);
      std::fflush(stdout);
    }
  }
  if (opt.json) {
    std::printf("%s\n", nlohmann::json{{"tasks", tasks}}.dump(2).c_str());
  } else {
    std::printf(
        "environment steps per second, medians over rounds of %.1f s windows interleaved with the "
        "raw physics (ratios are medians of per-round ratios); raw = mj_step alone / frame skip "
        "(raw_2t = 2 x raw_1t; raw_2t_run = two threads running it at once); VecEnv with %d "
        "environments; ppo/raw against raw_1t x the training's threads; train = end-to-end ppo / "
        "asdg with "
        "%s, %d thread%s; phases: medians in ms per iteration, update is "
        "wall-clock, "
        "policy_thr and value_thr are each network's working time (one thread each, waits left "
        "out)\n",
        kWindowSeconds, opt.num_envs,
        opt.train_config.empty() ? "the default settings" : opt.train_config.c_str(),
        opt.train_threads, opt.train_threads == 1 ? "" : "s");
    if (!phase_rows.empty()) {
      std::printf("\n%-18s %-6s %10s %10s %10s %10s %10s %10s %10s %10s\n", "phases (ms/iter)",
                  "preset", "inference", "env_step", "advantages", "update", "policy_thr",
                  "value_thr", "critic_fit", "partition");
      for (const auto& [id, phases] : phase_rows)
        for (const auto& [name, p] : phases.items())
          std::printf("%-18s %-6s %10.1f %10.1f %10.1f %10.1f %10.1f %10.1f %10.1f %10.1f\n",
                      id.c_str(), name.c_str(), p["inference"].get<double>(),
                      p["env_step"].get<double>(), p["advantages"].get<double>(),
                      p["update"].get<double>(), p["policy_update"].get<double>(),
                      p["value_update"].get<double>(), p["critic_fit"].get<double>(),
                      p["partition"].get<double>());
    }
  }
  return 0;
}

}  // namespace

void register_bench(CLI::App& app) {
  auto opt = std::make_shared<BenchOptions>();
  CLI::App* sub = app.add_subcommand("bench", "Throughput of physics and batched environments");
  sub->add_flag("--json", opt->json, "Print JSON");
  sub->add_option("--env", opt->envs, "Limit to these environment ids");
  sub->add_option("--env-plugin", opt->plugins, "Shared library adding tasks (repeatable)");
  sub->add_option("--seconds", opt->seconds,
                  "Measuring time per figure, split into interleaved 0.1 s windows")
      ->check(CLI::Range(0.05, 600.0));
  sub->add_option("--envs", opt->num_envs, "Environments in the VecEnv")
      ->check(CLI::Range(1, 4096));
  sub->add_option("--train-iterations", opt->train_iterations,
                  "Timed training iterations per task (0: skip the end-to-end figure)")
      ->check(CLI::Range(0, 1000));
  sub->add_option("--train-config", opt->train_config,
                  "Settings file of the end-to-end runs (key = value lines, as train --config)")
      ->check(CLI::ExistingFile);
  sub->add_option("--train-threads", opt->train_threads, "Threads of the end-to-end runs")
      ->check(CLI::Range(1, 256));
  sub->add_flag("--large", opt->large,
                "Add the tasks of 1,000 action dims (PointMass-n500, Quadratic-m1000-k200) to "
                "--env's, or measure them alone");
  sub->add_flag("--update", opt->update,
                "Instead: the update's FLOP rates for 64 and 256 wide networks and minibatches "
                "of 64 to 4096, beside a measured matrix-product peak (on the first --env, "
                "default Hopper-v4)");
  sub->add_option("--widths", opt->update_grid.widths, "With --update: the hidden widths")
      ->check(CLI::Range(1, 8192));
  sub->add_option("--minibatches", opt->update_grid.minibatches,
                  "With --update: the minibatch sizes (each divides 4096)")
      ->check(CLI::Range(1, 4096));
  sub->add_option("--threads", opt->update_grid.threads, "With --update: the thread counts")
      ->check(CLI::Range(1, 256));
  add_command(sub, [opt] { return run_bench(*opt); });
}

}  // namespace posa::cli
