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
#include "settings_cli.hpp"

namespace posa::cli {
namespace {

namespace fs = std::filesystem;

std::atomic<bool> g_interrupted{false};

extern "C" void on_sigint(int) {
  g_interrupted.store(true);
}

struct TrainOptions {
  algo::RunSpec config;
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

void write_config(const fs::path& dir, const algo::RunSpec& c) {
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
    dir = opt.out.empty() ? fs::path("runs") / (opt.config.env + "-" +
                                                estimator::preset_name(opt.config.estimator) +
                                                "-s" + std::to_string(opt.config.seed))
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
  const algo::RunSpec& cfg = trainer->spec();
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
    std::fprintf(
        stderr, "posa train: %s, %s, seed %llu, %ld steps (%ld iterations of %ld", cfg.env.c_str(),
        estimator::preset_name(cfg.estimator), static_cast<unsigned long long>(cfg.seed),
        total_iterations * cfg.global_batch_size(), total_iterations, cfg.global_batch_size());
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
  CLI::App* sub =
      app.add_subcommand("train", "Train a policy (PPO family) and write a run directory");
  // Settings from --config come first (see expand_config_file); the last
  // occurrence of an option wins, so the command line overrides the file.
  sub->add_option("--config",
                  "TOML/INI file of key = value lines, keys as the setting names "
                  "(learning_rate = 3e-4)");
  add_run_settings(sub, opt->config);
  sub->add_option("--out", opt->out, "Run directory (default runs/<env>-<estimator>-s<seed>)");
  sub->add_option("--resume", opt->resume, "Continue the run in this directory");
  sub->add_flag("--quiet", opt->quiet, "No progress output");
  sub->add_flag("--overwrite", opt->overwrite, "Replace a run already in --out");
  add_command(sub, [opt] { return run_train(*opt); });
}

}  // namespace posa::cli
