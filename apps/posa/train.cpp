// `posa train`: runs (or resumes) a training run into a directory holding
// progress.csv, config.json and checkpoint.posa.

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <mutex>
#include <optional>
#include <set>
#include <thread>

#include "commands.hpp"
#include "posa/algo/loop.hpp"
#include "posa/algo/run_dir.hpp"
#include "posa/algo/task.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/algo/training_alarms.hpp"
#include "posa/algo/training_eval.hpp"
#include "posa/algo/training_video.hpp"
#include "posa/core/error.hpp"
#include "posa/dist/communicator.hpp"
#include "settings_cli.hpp"

namespace posa::cli {
namespace {

namespace fs = std::filesystem;

struct TrainOptions {
  algo::RunSpec config;
  std::string out;
  std::string resume;
  bool quiet = false;
  bool overwrite = false;
  std::set<std::string> given;  // the settings the command line sets
};

void print_start(const algo::RunSpec& cfg, const fs::path& dir) {
  const long iterations = cfg.num_iterations();
  std::fprintf(stderr, "posa train: %s, %s, seed %llu, %ld steps (%ld iterations of %ld",
               cfg.env.c_str(), estimator::preset_name(cfg.estimator),
               static_cast<unsigned long long>(cfg.seed), iterations * cfg.global_batch_size(),
               iterations, cfg.global_batch_size());
  if (cfg.ranks > 1) std::fprintf(stderr, " on %d ranks", cfg.ranks);
  std::fprintf(stderr, ") -> %s\n", dir.c_str());
}

// Until the first iteration ends, a line every so often saying that it is
// still running: with wide networks or a large batch an iteration can
// take minutes (--policy-hidden 8000,8000 on Hopper-v4 had not ended its
// first after 60 s), and nothing else is printed until it ends. The
// first after 30 s, then at 2, 5, 10, 20, ... minutes.
// POSA_FIRST_NOTICE_SECONDS changes the 30 s (for the tests).
class FirstIterationNotice {
 public:
  explicit FirstIterationNotice(const algo::RunSpec& cfg)
      : thread_([this, batch = cfg.global_batch_size()] { watch(batch); }) {}
  ~FirstIterationNotice() { finish(); }
  FirstIterationNotice(const FirstIterationNotice&) = delete;
  FirstIterationNotice& operator=(const FirstIterationNotice&) = delete;
  // The first iteration has ended: no more notices.
  void finish() {
    {
      const std::lock_guard lock(mutex_);
      done_ = true;
    }
    wake_.notify_all();
    if (thread_.joinable()) thread_.join();
  }

 private:
  void watch(long batch) {
    const auto start = std::chrono::steady_clock::now();
    const char* first = std::getenv("POSA_FIRST_NOTICE_SECONDS");
    double next = first != nullptr ? std::atof(first) : 30.0;  // seconds
    std::unique_lock lock(mutex_);
    while (!wake_.wait_until(lock, start + std::chrono::duration<double>(next),
                             [this] { return done_; })) {
      std::fprintf(stderr,
                   "posa train: the first iteration (%ld steps) is still running after %s; the "
                   "progress line comes when it ends\n",
                   batch, duration_text(next).c_str());
      next = next < 120 ? 120 : next < 300 ? 300 : next * 2;
    }
  }
  static std::string duration_text(double seconds) {
    char text[32];
    if (seconds < 60) {
      std::snprintf(text, sizeof text, "%g s", seconds);
    } else {
      std::snprintf(text, sizeof text, "%.0f min", seconds / 60);
    }
    return text;
  }
  std::mutex mutex_;
  std::condition_variable wake_;
  bool done_ = false;
  std::thread thread_;  // last: it starts once the members it uses exist
};

// The progress line: rewritten in place on a terminal, every 10th
// iteration otherwise; and the share of time spent communicating.
struct ProgressLine {
  const algo::RunSpec& cfg;
  bool tty;
  double recent_return = std::nan("");
  double comm_seconds = 0.0, iteration_seconds = 0.0;

  void operator()(const algo::IterationStats& s) {
    comm_seconds += s.times.communication;
    iteration_seconds += static_cast<double>(cfg.global_batch_size()) / s.sps;
    if (!std::isnan(s.episode_return_mean)) recent_return = s.episode_return_mean;
    const long total = cfg.num_iterations();
    const bool last = s.iteration == total;
    if (!tty && s.iteration % 10 != 0 && !last) return;
    const double eta =
        s.wall_s / static_cast<double>(s.iteration) * static_cast<double>(total - s.iteration);
    std::fprintf(stderr, "%s[%ld/%ld] steps %ld  %.0f steps/s  ETA %.0fs  return %.1f%s",
                 tty ? "\r" : "", s.iteration, total, s.total_steps, s.sps, eta, recent_return,
                 tty ? "   " : "\n");
  }
  void finish(const algo::Trainer& trainer, const fs::path& dir) const {
    if (tty) std::fprintf(stderr, "\n");
    std::fprintf(stderr, "done: %ld steps in %s\n", trainer.total_steps(), dir.c_str());
    if (cfg.ranks > 1 && iteration_seconds > 0) {
      std::fprintf(stderr, "communication: %.1f%% of the training time (%.2f ms per iteration)\n",
                   100.0 * comm_seconds / iteration_seconds,
                   1e3 * comm_seconds / static_cast<double>(cfg.num_iterations()));
    }
  }
};

// Under mpirun every rank runs this; rank 0 alone reads and writes the run
// directory, and an error on any rank ends the job (main's
// dist::abort_job).
int run_train(TrainOptions& opt) {
  dist::Communicator& comm = dist::world();
  const bool writer = comm.rank() == 0;
  const bool resuming = !opt.resume.empty();
  const fs::path dir = resuming          ? fs::path(opt.resume)
                       : opt.out.empty() ? algo::default_run_dir(opt.config)
                                         : fs::path(opt.out);
  // The trainer first: a setting that cannot be honoured fails before an
  // --overwrite removes the run that is there.
  POSA_REQUIRE(!resuming || (opt.out.empty() && !opt.overwrite),
               std::string(opt.out.empty() ? "--overwrite" : "--out") +
                   " cannot be used with --resume: a resumed run continues in its own directory");
  std::unique_ptr<algo::Trainer> trainer =
      resuming
          ? algo::resume_trainer(dir, comm, nullptr, algo::resume_changes(opt.config, opt.given))
          : std::make_unique<algo::Trainer>(opt.config, &comm);
  // Likewise a run that cannot record (no GL, no ffmpeg, no model).
  std::optional<algo::TrainingRecorder> recorder;
  if (writer && trainer->spec().video_every > 0)
    recorder.emplace(trainer->spec(), algo::task_factory(trainer->spec()), dir);
  std::optional<algo::RunDirectory> run;
  if (writer) {
    run.emplace(resuming ? algo::RunDirectory::open(dir)
                         : algo::RunDirectory::create(dir, opt.overwrite));
    run->start(trainer->spec(), resuming ? trainer->iteration() : -1);
  }
  const algo::RunSpec& cfg = trainer->spec();
  const bool quiet = opt.quiet || !writer;
  if (!quiet) print_start(cfg, dir);

  const std::string threads = threads_warning(cfg, std::thread::hardware_concurrency());
  if (writer && !threads.empty()) std::fprintf(stderr, "%s\n", threads.c_str());
  const std::string rank =
      algo::critic_rank_warning(cfg, trainer->estimator(), trainer->envs().env(0).true_partition());
  if (writer && !rank.empty()) std::fprintf(stderr, "%s\n", rank.c_str());
  ProgressLine line{cfg, isatty(STDERR_FILENO) != 0 && !quiet};
  std::optional<algo::TrainingEvaluator> evaluator;
  if (cfg.eval_every > 0)
    evaluator.emplace(cfg, algo::task_factory(cfg), run ? &*run : nullptr,
                      resuming ? trainer->iteration() : -1);
  if (evaluator && resuming) evaluator->finish_cut_off(*trainer);
  const algo::StopOnSignals signals;
  algo::LoopHooks hooks;
  hooks.stop = [&evaluator] {
    return algo::StopOnSignals::requested() || (evaluator && evaluator->reached_target());
  };
  algo::TrainingAlarms alarms(cfg);
  std::optional<FirstIterationNotice> notice;
  if (!quiet) notice.emplace(cfg);
  hooks.after_iteration = [&](const algo::IterationStats& s) {
    if (notice) notice.reset();
    if (!quiet) line(s);
    if (writer)
      for (const std::string& alarm : alarms.after_iteration(s))
        std::fprintf(stderr, "%s%s\n", line.tty ? "\n" : "", alarm.c_str());
    if (recorder) {
      const fs::path video = recorder->after_iteration(*trainer);
      if (!video.empty() && !quiet)
        std::fprintf(stderr, "%svideo at %ld steps: %s\n", line.tty ? "\n" : "", s.total_steps,
                     video.c_str());
    }
    if (!evaluator) return;
    const auto e = evaluator->after_iteration(*trainer);
    if (e && !quiet)
      std::fprintf(stderr,
                   "%seval at %ld steps: mean %.1f, std %.1f over %d episodes (best %.1f)\n",
                   line.tty ? "\n" : "", s.total_steps, e->mean, e->std, cfg.eval_episodes,
                   evaluator->best_mean());
  };
  const algo::LoopEnd end = algo::run_loop(*trainer, run ? &*run : nullptr, hooks);
  if (end == algo::LoopEnd::kStopped && evaluator && evaluator->reached_target()) {
    if (!quiet)
      std::fprintf(stderr, "reached the return target %g at %ld steps: stopped, saved to %s\n",
                   *cfg.stop_at_return, trainer->total_steps(), dir.c_str());
    return 0;
  }
  if (end == algo::LoopEnd::kStopped) {  // interrupted, on this rank or another
    if (line.tty) std::fprintf(stderr, "\n");
    if (writer) {
      std::fprintf(stderr,
                   "interrupted: saved iteration %ld to %s; continue with posa train --resume %s\n",
                   trainer->iteration(), run->checkpoint_path().c_str(), dir.c_str());
    }
    return 130;
  }
  if (!quiet) line.finish(*trainer, dir);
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
  // Expanded like --config; declared for the help text.
  static const std::string tuned_help =
      "start from the task's tuned settings (configs/tuned/<env>.toml; --config and the "
      "command line override them)";
  sub->add_flag("--tuned", tuned_help);
  add_run_settings(sub, opt->config, &opt->given);
  sub->add_option("--out", opt->out, "Run directory (default runs/<env>-<estimator>-s<seed>)");
  sub->add_option("--resume", opt->resume,
                  "Continue the run in this directory (with its settings; --steps, --threads, "
                  "--checkpoint-every, --checkpoint-seconds and --snapshot-every may change)");
  sub->add_flag("--quiet", opt->quiet, "No progress output");
  sub->add_flag("--overwrite", opt->overwrite, "Replace a run already in --out");
  add_command(sub, [opt] { return run_train(*opt); });
}

}  // namespace posa::cli
