#include "posa/algo/run_dir.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <sstream>

#include "posa/algo/task.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/algo/training_eval.hpp"
#include "posa/core/error.hpp"
#include "posa/core/number_text.hpp"
#include "posa/io/checkpoint.hpp"
#include "posa/version.hpp"

namespace posa::algo {
namespace fs = std::filesystem;
namespace {

std::string fmt(double v) {
  return std::isnan(v) ? std::string() : number_text(v);
}

}  // namespace

const std::vector<std::string>& progress_columns() {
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

std::vector<std::string> progress_row(const IterationStats& s) {
  const bool critic = !std::isnan(s.critic_loss);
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
          s.critic_epochs > 0 || critic ? std::to_string(s.critic_epochs) : "",
          critic ? fmt(s.baseline_scale) : "",
          fmt(s.learning_rate),
          fmt(s.grad_norm),
          std::to_string(s.subspaces),
          s.partition};
}

fs::path default_run_dir(const RunSpec& spec) {
  return fs::path("runs") / (spec.env + "-" + estimator::preset_name(spec.estimator) + "-s" +
                             std::to_string(spec.seed));
}

RunDirectory RunDirectory::create(const fs::path& dir, bool overwrite) {
  RunDirectory run(dir);  // the lock first
  if (overwrite) {
    for (const char* f :
         {"checkpoint.posa", "progress.csv", "config.json", "eval.csv", "best.posa"})
      fs::remove(dir / f);
    fs::remove_all(dir / "tb");
    fs::remove_all(dir / "videos");
    fs::remove_all(dir / "snapshots");
  }
  POSA_REQUIRE(!fs::exists(dir / "checkpoint.posa"),
               dir.string() +
                   " already holds a run: resume it, overwrite it or choose another "
                   "directory");
  // A run that ended before its first checkpoint still has its logs.
  std::string files;
  for (const char* f : {"config.json", "progress.csv", "eval.csv"})
    if (fs::exists(dir / f)) files += std::string(files.empty() ? "" : ", ") + f;
  POSA_REQUIRE(files.empty(), dir.string() + " already holds a run's " + files +
                                  " (without a checkpoint, so it cannot be resumed): overwrite "
                                  "it or choose another directory");
  return run;
}

RunDirectory RunDirectory::open(const fs::path& dir) {
  POSA_REQUIRE(fs::exists(dir / "checkpoint.posa"), dir.string() + ": no checkpoint.posa there");
  return RunDirectory(dir);
}

void RunDirectory::start(const RunSpec& spec, long resume_after) {
  // Every log checked before any file is written.
  if (resume_after >= 0) check_logs(dir_, spec, resume_after);
  nlohmann::json j = spec;
  j["version"] = kVersion;
  const std::string text = j.dump(2) + "\n";
  io::write_file_atomic(dir_ / "config.json", {text.begin(), text.end()});
  progress_ =
      std::make_unique<io::ProgressLog>(dir_ / "progress.csv", progress_columns(), resume_after);
  if (spec.tensorboard) {
    tensorboard_ = std::make_unique<io::EventWriter>(dir_ / "tb");
    // Indented four spaces: TensorBoard's text plugin shows markdown.
    std::string config;
    std::istringstream lines(j.dump(2));
    for (std::string line; std::getline(lines, line);) config += "    " + line + "\n";
    tensorboard_->text("config", config, 0);
  }
}

void RunDirectory::log(const IterationStats& stats) {
  POSA_REQUIRE(progress_ != nullptr, "the run directory has not been started");
  const std::vector<std::string> row = progress_row(stats);
  progress_->write_row(row);
  if (tensorboard_) log_scalars(*tensorboard_, progress_columns(), row, stats.total_steps);
}

void check_logs(const fs::path& dir, const RunSpec& spec, long iteration) {
  (void)io::resumable_rows(dir / "progress.csv", progress_columns(), iteration);
  if (spec.eval_every > 0)
    (void)io::resumable_rows(dir / "eval.csv", eval_columns(), iteration, spec.eval_every);
}

void log_scalars(io::EventWriter& writer, const std::vector<std::string>& columns,
                 const std::vector<std::string>& row, long step) {
  for (std::size_t i = 0; i < columns.size() && i < row.size(); ++i) {
    char* end = nullptr;
    const double v = std::strtod(row[i].c_str(), &end);
    if (!row[i].empty() && end != nullptr && *end == '\0' && std::isfinite(v))
      writer.scalar(columns[i], v, step);
  }
}

void RunDirectory::save(const io::Checkpoint& checkpoint) const {
  checkpoint.write(checkpoint_path());
}

fs::path RunDirectory::save_snapshot(const io::Checkpoint& checkpoint, long total_steps) const {
  char name[40];
  std::snprintf(name, sizeof name, "steps_%09ld.posa", total_steps);
  const fs::path dir = dir_ / "snapshots";
  fs::create_directories(dir);
  checkpoint.write(dir / name);
  return dir / name;
}

std::function<void(RunSpec&)> resume_changes(
    const RunSpec& asked, const std::set<std::string>& given,
    const std::function<std::string(const Setting&)>& name_of) {
  RunSpec file_args = asked;  // file arguments as a run records them
  file_args.env_plugin = absolute_paths(file_args.env_plugin);
  file_args.env_arg = absolute_file_options(file_args.env_arg);
  const auto name = [name_of](const Setting& s) { return name_of ? name_of(s) : s.flag(); };
  return [file_args, given, name](RunSpec& run) {
    std::string changeable;
    for (const Setting& s : settings())
      if (may_change_on_resume(s.name)) changeable += (changeable.empty() ? "" : ", ") + name(s);
    for (const Setting& s : settings()) {
      if (given.count(std::string(s.name)) == 0) continue;
      const std::string value = s.text(file_args);
      if (may_change_on_resume(s.name)) {
        s.set(run, value);
      } else {
        POSA_REQUIRE(value == s.text(run),
                     name(s) + " " + value + " differs from the run's config (" + s.text(run) +
                         "): a resumed run keeps its settings; only " + changeable + " may change");
      }
    }
  };
}

std::unique_ptr<Trainer> resume_trainer(const fs::path& dir, dist::Communicator& comm,
                                        env::EnvFactory make_env,
                                        const std::function<void(RunSpec&)>& amend) {
  std::vector<std::uint8_t> bytes;
  const fs::path ck = dir / "checkpoint.posa";
  if (comm.rank() == 0) {
    POSA_REQUIRE(fs::exists(ck), dir.string() + ": no checkpoint.posa there");
    bytes = io::read_file(ck);
  }
  comm.broadcast_bytes(bytes);
  return Trainer::from_checkpoint(io::Checkpoint::decode(bytes, ck.string()), &comm,
                                  std::move(make_env), amend);
}

}  // namespace posa::algo
