// `posa train`: runs (or resumes) a training run into a directory holding
// progress.csv, config.json and checkpoint.posa.

#include <unistd.h>

#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/core/error.hpp"
#include "posa/dist/communicator.hpp"
#include "posa/io/checkpoint.hpp"
#include "posa/io/progress_log.hpp"
#include "posa/version.hpp"

namespace posa::cli {
namespace {

namespace fs = std::filesystem;

std::atomic<bool> g_interrupted{false};

extern "C" void on_sigint(int) {
  g_interrupted.store(true);
}

struct TrainOptions {
  algo::TrainConfig config;
  std::string out;
  std::string resume;
  bool quiet = false;
  bool overwrite = false;
};

std::string fmt(double v) {
  if (std::isnan(v)) return "";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

const std::vector<std::string>& columns() {
  static const std::vector<std::string> c{"iteration",
                                          "total_steps",
                                          "wall_s",
                                          "sps",
                                          "episode_return_mean",
                                          "episodes",
                                          "policy_loss",
                                          "value_loss",
                                          "critic_loss",
                                          "approx_kl",
                                          "clip_frac",
                                          "entropy",
                                          "explained_variance",
                                          "critic_explained_variance",
                                          "critic_epochs",
                                          "baseline_scale",
                                          "learning_rate",
                                          "grad_norm",
                                          "subspaces",
                                          "partition"};
  return c;
}

std::vector<std::string> row(const algo::IterationStats& s) {
  return {std::to_string(s.iteration),
          std::to_string(s.total_steps),
          fmt(s.wall_s),
          fmt(s.sps),
          fmt(s.episode_return_mean),
          std::to_string(s.episodes),
          fmt(s.policy_loss),
          fmt(s.value_loss),
          fmt(s.critic_loss),
          fmt(s.approx_kl),
          fmt(s.clip_frac),
          fmt(s.entropy),
          fmt(s.explained_variance),
          fmt(s.critic_explained_variance),
          s.critic_epochs > 0 || !std::isnan(s.critic_loss) ? std::to_string(s.critic_epochs) : "",
          std::isnan(s.critic_loss) ? "" : fmt(s.baseline_scale),
          fmt(s.learning_rate),
          fmt(s.grad_norm),
          std::to_string(s.subspaces),
          s.partition};
}

void write_config(const fs::path& dir, const algo::TrainConfig& c) {
  nlohmann::json j = c;
  j["version"] = kVersion;
  const std::string text = j.dump(2) + "\n";
  io::write_file_atomic(dir / "config.json", {text.begin(), text.end()});
}

// Under mpirun every rank runs this; rank 0 alone reads and writes the run
// directory (the checkpoint it resumes from is broadcast to the others, so
// they need no shared file system), and an error on any rank ends the job
// (main's dist::abort_job).
int run_train(TrainOptions& opt) {
  dist::Communicator& comm = dist::world();
  const bool writer = comm.rank() == 0;
  std::unique_ptr<algo::Trainer> trainer;
  fs::path dir;
  if (!opt.resume.empty()) {
    dir = opt.resume;
    const fs::path ck = dir / "checkpoint.posa";
    std::vector<std::uint8_t> bytes;
    if (writer) {
      POSA_REQUIRE(fs::exists(ck), "--resume " + dir.string() + ": no checkpoint.posa there");
      bytes = io::read_file(ck);
    }
    comm.broadcast_bytes(bytes);
    trainer = algo::Trainer::from_checkpoint(io::Checkpoint::decode(bytes, ck.string()), &comm);
  } else {
    trainer = std::make_unique<algo::Trainer>(opt.config, &comm);
    dir = opt.out.empty() ? fs::path("runs") / (opt.config.env + "-" + opt.config.estimator + "-s" +
                                                std::to_string(opt.config.seed))
                          : fs::path(opt.out);
    if (writer) {
      if (opt.overwrite) {
        for (const char* f : {"checkpoint.posa", "progress.csv", "config.json"})
          fs::remove(dir / f);
      }
      POSA_REQUIRE(!fs::exists(dir / "checkpoint.posa"),
                   dir.string() + " already holds a run; use --resume " + dir.string() +
                       ", --overwrite or another --out");
      fs::create_directories(dir);
    }
  }
  const algo::TrainConfig& cfg = trainer->config();
  std::unique_ptr<io::ProgressLog> log;
  if (writer) {
    write_config(dir, cfg);
    log = std::make_unique<io::ProgressLog>(dir / "progress.csv", columns(),
                                            opt.resume.empty() ? -1 : trainer->iteration());
  }
  const fs::path ck_path = dir / "checkpoint.posa";
  // A collective in a distributed run: every rank calls it, rank 0 writes.
  const auto save = [&] {
    const io::Checkpoint ck = trainer->checkpoint();
    if (writer) ck.write(ck_path);
  };
  if (opt.resume.empty()) save();

  std::signal(SIGINT, on_sigint);
  std::signal(SIGTERM, on_sigint);
  const bool quiet = opt.quiet || !writer;
  const bool tty = isatty(STDERR_FILENO) != 0 && !quiet;
  const long total_iterations = cfg.num_iterations();
  if (!quiet) {
    std::fprintf(stderr, "posa train: %s, %s, seed %llu, %ld steps (%ld iterations of %ld",
                 cfg.env.c_str(), cfg.estimator.c_str(), static_cast<unsigned long long>(cfg.seed),
                 total_iterations * cfg.global_batch_size(), total_iterations,
                 cfg.global_batch_size());
    if (cfg.ranks > 1) std::fprintf(stderr, " on %d ranks", cfg.ranks);
    std::fprintf(stderr, ") -> %s\n", dir.c_str());
  }
  double recent_return = std::nan("");
  double comm_seconds = 0.0, iteration_seconds = 0.0;
  // Every rank stops at the same iteration when any was interrupted.
  while (!trainer->done() && !comm.any(g_interrupted.load())) {
    const algo::IterationStats s = trainer->iterate();
    comm_seconds += s.times.communication;
    iteration_seconds += static_cast<double>(cfg.global_batch_size()) / s.sps;
    if (log) log->write_row(row(s));
    if (!std::isnan(s.episode_return_mean)) recent_return = s.episode_return_mean;
    if (s.iteration % cfg.checkpoint_every == 0 || trainer->done()) save();
    const double eta = s.wall_s / static_cast<double>(s.iteration) *
                       static_cast<double>(total_iterations - s.iteration);
    if (tty || (!quiet && (s.iteration % 10 == 0 || trainer->done()))) {
      std::fprintf(stderr, "%s[%ld/%ld] steps %ld  %.0f steps/s  ETA %.0fs  return %.1f%s",
                   tty ? "\r" : "", s.iteration, total_iterations, s.total_steps, s.sps, eta,
                   recent_return, tty ? "   " : "\n");
    }
  }
  if (tty) std::fprintf(stderr, "\n");
  if (!trainer->done()) {  // interrupted, on this rank or another
    save();
    if (writer) {
      std::fprintf(stderr,
                   "interrupted: saved iteration %ld to %s; continue with posa train --resume %s\n",
                   trainer->iteration(), ck_path.c_str(), dir.c_str());
    }
    return 130;
  }
  if (!quiet) {
    std::fprintf(stderr, "done: %ld steps in %s\n", trainer->total_steps(), dir.c_str());
    if (cfg.ranks > 1 && iteration_seconds > 0) {
      std::fprintf(stderr, "communication: %.1f%% of the training time (%.2f ms per iteration)\n",
                   100.0 * comm_seconds / iteration_seconds,
                   1e3 * comm_seconds / static_cast<double>(total_iterations));
    }
  }
  return 0;
}

}  // namespace

void register_train(CLI::App& app) {
  auto opt = std::make_shared<TrainOptions>();
  algo::TrainConfig& c = opt->config;
  CLI::App* sub =
      app.add_subcommand("train", "Train a policy (PPO family) and write a run directory");
  // Settings from --config come first (see expand_config_file); the last
  // occurrence of an option wins, so the command line overrides the file.
  sub->option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  sub->add_option("--config",
                  "TOML/INI file of key = value lines, keys as these option names (lr = 3e-4)");
  sub->add_option("--env", c.env, "Environment id (see posa envs)")->capture_default_str();
  sub->add_option("--env-arg", c.env_args, "Task option key=value (repeatable)");
  sub->add_option("--estimator", c.estimator,
                  "Estimator preset: ppo, gadb, adfb, asdg (ESTIMATORS.md)")
      ->check(CLI::IsMember({"ppo", "gadb", "adfb", "asdg"}))
      ->capture_default_str();
  sub->add_option("--subspaces", c.subspaces,
                  "Action blocks K: a number, auto (learned K) or true (the task's known "
                  "partition); default per preset");
  sub->add_option("--baseline", c.baseline,
                  "Per-block baseline: none, rb, stein; default per preset")
      ->check(CLI::IsMember({"none", "rb", "stein"}));
  sub->add_flag_function(
      "--stein", [&c](std::int64_t) { c.baseline = "stein"; }, "Same as --baseline stein");
  sub->add_option("--steps", c.total_steps, "Environment steps in total")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--seed", c.seed, "Random seed")->capture_default_str();
  sub->add_option("--envs", c.num_envs, "Parallel environments")
      ->check(CLI::Range(1, 4096))
      ->capture_default_str();
  sub->add_option("--threads", c.threads, "Threads stepping environments")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  sub->add_option("--out", opt->out, "Run directory (default runs/<env>-<estimator>-s<seed>)");
  sub->add_option("--resume", opt->resume, "Continue the run in this directory");
  sub->add_option("--checkpoint-every", c.checkpoint_every, "Checkpoint every N iterations")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--steps-per-iteration", c.steps_per_iteration,
                  "Rollout length over all environments")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--epochs", c.epochs, "Update epochs per iteration")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--minibatches", c.minibatches, "Minibatches per epoch")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--lr", c.learning_rate, "Adam learning rate")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--anneal-lr", c.anneal_lr, "Anneal the learning rate linearly to 0")
      ->capture_default_str();
  sub->add_option("--gamma", c.gamma,
                  "Discount in [0, 1]; default the task's: 0.99, and 0 for the quadratic tasks, "
                  "where an action affects only its own step's reward")
      ->check(CLI::Range(0.0, 1.0));
  sub->add_option("--gae-lambda", c.gae_lambda, "GAE lambda")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  sub->add_option("--clip", c.clip, "Surrogate clip epsilon")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  sub->add_option("--clip-value", c.clip_value, "Clip the value loss")->capture_default_str();
  sub->add_option("--value-coef", c.value_coef, "Value loss coefficient")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  sub->add_option("--entropy-coef", c.entropy_coef, "Entropy bonus coefficient")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  sub->add_option("--max-grad-norm", c.max_grad_norm, "Global gradient-norm clip")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--adam-epsilon", c.adam_epsilon, "Adam epsilon")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--normalize-obs", c.normalize_obs, "Running observation normalisation")
      ->capture_default_str();
  sub->add_option("--scale-reward", c.scale_reward, "Reward scaling by the return's running std")
      ->capture_default_str();
  sub->add_option("--obs-clip", c.obs_clip, "Clip of normalised observations")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--reward-clip", c.reward_clip, "Clip of scaled rewards")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--policy-hidden", c.policy_hidden, "Policy hidden layer sizes")
      ->delimiter(',')
      ->capture_default_str();
  sub->add_option("--value-hidden", c.value_hidden, "Value hidden layer sizes")
      ->delimiter(',')
      ->capture_default_str();
  sub->add_option("--activation", c.activation, "Hidden activation")
      ->check(CLI::IsMember({"tanh", "relu"}))
      ->capture_default_str();
  sub->add_option("--init-log-std", c.init_log_std, "Initial log standard deviation")
      ->capture_default_str();
  sub->add_option("--cov", c.covariance, "Covariance factor: diag or block; default per preset")
      ->check(CLI::IsMember({"diag", "block"}));
  sub->add_option("--critic-hidden", c.critic_hidden,
                  "Critic hidden layer sizes (state and deep networks)")
      ->delimiter(',')
      ->capture_default_str();
  sub->add_option("--critic-fm", c.critic_fm, "Critic factorization-machine latent size")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--critic-epochs", c.critic_epochs, "Critic epochs per iteration")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--critic-minibatches", c.critic_minibatches, "Critic minibatches per epoch")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--critic-lr", c.critic_lr, "Critic Adam learning rate")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--critic-weight-decay", c.critic_weight_decay, "Critic L2 weight decay")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  sub->add_option("--critic-replay", c.critic_replay,
                  "Batches the critic fits on (the latest and those before it)")
      ->check(CLI::Range(1, 64))
      ->capture_default_str();
  sub->add_option("--critic-holdout", c.critic_holdout,
                  "Share of each batch held out of the critic's fit to stop it early (0: fit "
                  "every epoch on all samples)")
      ->check(CLI::Range(0.0, 0.5))
      ->capture_default_str();
  sub->add_option("--critic-shrink", c.critic_shrink,
                  "Scale the critic's baselines by the previous batch's regression coefficient "
                  "of the advantages on the critic (true/false)")
      ->capture_default_str();
  sub->add_option("--partition-auto-rule", c.partition_auto_rule,
                  std::string("auto K rule: ") + partition::auto_k_rule_choices())
      ->capture_default_str();
  sub->add_option(
         "--partition-method", c.partition_method,
         std::string("K-way split of the Hessian graph: ") + partition::split_method_choices())
      ->capture_default_str();
  sub->add_option("--partition-tau", c.partition_tau,
                  "auto K threshold, relative to the median edge")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--partition-smoothing", c.partition_smoothing,
                  "Hessian smoothing alpha over iterations")
      ->check(CLI::Range(0.0, 0.999999))
      ->capture_default_str();
  sub->add_option("--partition-warmup", c.partition_warmup,
                  "Iterations with K = 1 before the first learned partition")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  sub->add_option("--partition-patience", c.partition_patience,
                  "Updates a new split must persist before it is adopted")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--partition-statistic", c.partition_statistic,
                  "Batch average of V V^T: abs-of-mean or mean-of-abs")
      ->check(CLI::IsMember({"abs-of-mean", "mean-of-abs"}))
      ->capture_default_str();
  sub->add_flag("--quiet", opt->quiet, "No progress output");
  sub->add_flag("--overwrite", opt->overwrite, "Replace a run already in --out");
  add_command(sub, [opt] { return run_train(*opt); });
}

}  // namespace posa::cli
