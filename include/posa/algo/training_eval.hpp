#pragma once
// Evaluation during training (eval_every > 0): after every eval_every-th
// iteration, eval_episodes episodes of the current policy, with the
// observation statistics frozen as they are, on environments of their own
// (reset seeds from stream (seed, 0xE7A1), never the training
// environments'), split over the trainer's thread pool. Each evaluation
// is a row of DIR/eval.csv (flushed; resumed like progress.csv); the best
// mean so far has its checkpoint in DIR/best.posa (atomic); a mean at or
// above stop_at_return ends the run.
//
// Episodes are deterministic (the policy's mean) unless eval_stochastic;
// stochastic episode k draws its noise from stream (seed, 0xE7A2 + k), so
// a row does not depend on the thread count. One process only: a
// distributed run refuses eval_every.

#include <limits>
#include <memory>
#include <optional>

#include "posa/algo/evaluate.hpp"
#include "posa/algo/run_dir.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/io/progress_log.hpp"

namespace posa::algo {

// The columns of eval.csv.
std::vector<std::string> eval_columns();

class TrainingEvaluator {
 public:
  // `make_env` makes the evaluation environments (the run's task);
  // `dir` may be null (nothing written). `resume_after` as for
  // RunDirectory::start (-1: a fresh run); a resumed run's best mean is
  // read back from its eval.csv.
  TrainingEvaluator(const RunSpec& spec, const env::EnvFactory& make_env, const RunDirectory* dir,
                    long resume_after);

  // After an iteration: evaluates when one is due, logs and saves. Returns
  // the evaluation when it ran.
  std::optional<Evaluation> after_iteration(Trainer& trainer);
  // Whether the last evaluation reached stop_at_return.
  [[nodiscard]] bool reached_target() const { return reached_; }
  [[nodiscard]] double best_mean() const { return best_; }
  // Resuming, before the first iteration: the evaluation after the
  // checkpoint's iteration that a crash cut off (its eval.csv row, or the
  // best.posa of a best one), done now. The resumed trainer is in the
  // state that was to be evaluated, so the row is the one that was lost.
  void finish_cut_off(Trainer& trainer);

 private:
  struct Logged {
    double best = -std::numeric_limits<double>::infinity();
    long best_at = -1, last = 0;  // iterations; last: -1 for a fresh run
  };
  static Logged read_logged(const std::filesystem::path& path);
  Evaluation evaluate(Trainer& trainer);

  RunSpec spec_;
  std::vector<std::unique_ptr<env::Env>> envs_;  // one per pool thread
  const RunDirectory* dir_;
  std::unique_ptr<io::ProgressLog> log_;
  Logged logged_{.best = 0, .best_at = -1, .last = -1};
  double best_;
  bool reached_ = false;
};

}  // namespace posa::algo
