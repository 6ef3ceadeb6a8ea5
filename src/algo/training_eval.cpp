#include "posa/algo/training_eval.hpp"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <sstream>

#include "posa/algo/saved_policy.hpp"
#include "posa/core/error.hpp"
#include "posa/core/number_text.hpp"
#include "posa/io/checkpoint.hpp"

namespace posa::algo {
namespace {

constexpr std::uint64_t kSeedStream = 0xE7A1, kNoiseStream = 0xE7A2;

}  // namespace

// The best mean of the rows of a resumed run's eval.csv (those it keeps,
// checked), its iteration, and the last row's.
TrainingEvaluator::Logged TrainingEvaluator::read_logged(const std::filesystem::path& path) {
  Logged logged;
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);  // header
  while (std::getline(in, line)) {
    std::stringstream row(line);
    std::string iteration, steps, mean;
    std::getline(row, iteration, ',');
    std::getline(row, steps, ',');
    std::getline(row, mean, ',');
    logged.last = std::stol(iteration);
    if (std::stod(mean) > logged.best) {
      logged.best = std::stod(mean);
      logged.best_at = logged.last;
    }
  }
  return logged;
}

std::vector<std::string> eval_columns() {
  return {"iteration",       "total_steps",     "eval_return_mean", "eval_return_std",
          "eval_return_min", "eval_return_max", "eval_length_mean"};
}

TrainingEvaluator::TrainingEvaluator(const RunSpec& spec, const env::EnvFactory& make_env,
                                     const RunDirectory* dir, long resume_after)
    : spec_(spec), dir_(dir), best_(-std::numeric_limits<double>::infinity()) {
  POSA_REQUIRE(spec.eval_every > 0, "TrainingEvaluator needs eval_every > 0");
  POSA_REQUIRE(spec.ranks == 1,
               "evaluation during training (eval_every) runs in one process; "
               "this run has " +
                   std::to_string(spec.ranks) + " ranks");
  for (int t = 0; t < spec.threads; ++t) envs_.push_back(make_env());
  if (dir_ == nullptr) return;
  const auto path = dir_->path() / "eval.csv";
  // The rows kept are checked first (an evaluation per eval_every
  // iterations up to the checkpoint's), then read back.
  log_ = std::make_unique<io::ProgressLog>(path, eval_columns(), resume_after, spec.eval_every);
  if (resume_after >= 0) {
    logged_ = read_logged(path);
    best_ = logged_.best;
  }
}

Evaluation TrainingEvaluator::evaluate(Trainer& trainer) {
  SavedPolicy snapshot = current_policy(trainer);
  const int n = spec_.eval_episodes;
  const int tasks = std::min<int>(n, static_cast<int>(envs_.size()));
  std::vector<SavedPolicy> copies(static_cast<size_t>(tasks), snapshot);
  const std::vector<std::uint64_t> reset_seeds = evaluation_seeds(spec_.seed, n, kSeedStream);
  Evaluation e;
  e.returns.resize(static_cast<size_t>(n));
  e.lengths.resize(static_cast<size_t>(n));
  // Task t plays episodes t, t + tasks, ... on its own environment.
  trainer.pool().run(tasks, [&](int t) {
    for (int k = t; k < n; k += tasks) {
      Rng noise(spec_.seed, kNoiseStream + static_cast<std::uint64_t>(k));
      const Episode ep =
          run_episode(copies[static_cast<size_t>(t)], *envs_[static_cast<size_t>(t)],
                      reset_seeds[static_cast<size_t>(k)], !spec_.eval_stochastic, noise);
      e.returns[static_cast<size_t>(k)] = ep.episode_return;
      e.lengths[static_cast<size_t>(k)] = ep.length;
    }
  });
  summarize(e);
  return e;
}

std::optional<Evaluation> TrainingEvaluator::after_iteration(Trainer& trainer) {
  if (trainer.iteration() % spec_.eval_every != 0 && !trainer.done()) return std::nullopt;
  const Evaluation e = evaluate(trainer);
  double mean_length = 0.0;
  for (int l : e.lengths) mean_length += l / static_cast<double>(e.lengths.size());
  const std::vector<std::string> row{std::to_string(trainer.iteration()),
                                     std::to_string(trainer.total_steps()),
                                     number_text(e.mean),
                                     number_text(e.std),
                                     number_text(e.min),
                                     number_text(e.max),
                                     number_text(mean_length)};
  if (log_) log_->write_row(row);
  if (dir_ != nullptr && dir_->tensorboard() != nullptr)
    log_scalars(*dir_->tensorboard(), eval_columns(), row, trainer.total_steps());
  if (e.mean > best_) {
    best_ = e.mean;
    if (dir_ != nullptr) trainer.checkpoint().write(dir_->path() / "best.posa");
  }
  reached_ = spec_.stop_at_return && e.mean >= *spec_.stop_at_return;
  return e;
}

void TrainingEvaluator::finish_cut_off(Trainer& trainer) {
  if (dir_ == nullptr || logged_.last < 0) return;
  const long k = trainer.iteration();
  // Due after every eval_every-th iteration and after the last (a run that
  // ends between multiples is evaluated at its end too).
  const bool due = k > 0 && (k % spec_.eval_every == 0 || trainer.done());
  if (due && logged_.last != k) {
    (void)after_iteration(trainer);  // its row, and best.posa if it is the best
    return;
  }
  if (logged_.best_at != k) return;
  long saved = -1;
  try {
    saved = read_best_policy(dir_->path()).iteration;
  } catch (const Error&) {  // missing or unreadable: written again
  }
  if (saved != k) trainer.checkpoint().write(dir_->path() / "best.posa");
}

}  // namespace posa::algo
