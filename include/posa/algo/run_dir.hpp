#pragma once
// A run directory: config.json (the resolved specification), progress.csv
// (one flushed row per iteration) and checkpoint.posa (written
// atomically). In a distributed run rank 0 alone reads and writes it: the
// checkpoint a run resumes from is broadcast to the other ranks, so they
// need no shared file system.

#include <filesystem>
#include <functional>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "posa/algo/spec.hpp"
#include "posa/algo/stats.hpp"
#include "posa/dist/communicator.hpp"
#include "posa/env/registry.hpp"
#include "posa/io/dir_lock.hpp"
#include "posa/io/progress_log.hpp"
#include "posa/io/tensorboard.hpp"

namespace posa::io {
class Checkpoint;
}

namespace posa::algo {

class Trainer;

// The columns of progress.csv and one iteration's row, formatted.
const std::vector<std::string>& progress_columns();
std::vector<std::string> progress_row(const IterationStats& stats);

// The directory a run of `spec` goes to when none is given:
// runs/<env>-<estimator>-s<seed>.
std::filesystem::path default_run_dir(const RunSpec& spec);

class RunDirectory {
 public:
  // A new run: an Error if `dir` holds one (a checkpoint, or the logs of
  // a run that ended before its first), unless `overwrite`, which removes
  // the run's files first. Both take the
  // directory's lock (io::DirectoryLock) for the object's lifetime, first:
  // a second writer, even one overwriting, fails before touching a file.
  static RunDirectory create(const std::filesystem::path& dir, bool overwrite);
  // The run in `dir`, to continue: an Error if it has no checkpoint.
  static RunDirectory open(const std::filesystem::path& dir);

  [[nodiscard]] const std::filesystem::path& path() const { return dir_; }
  [[nodiscard]] std::filesystem::path checkpoint_path() const { return dir_ / "checkpoint.posa"; }

  // Writes config.json and opens progress.csv: a fresh one, or (resuming
  // after `resume_after` iterations) the rows up to that iteration kept,
  // once check_logs has found them all there (an Error before any file is
  // written otherwise).
  void start(const RunSpec& spec, long resume_after);
  void log(const IterationStats& stats);
  void save(const io::Checkpoint& checkpoint) const;
  // Keeps a copy of `checkpoint`, taken after `total_steps` steps, as
  // DIR/snapshots/steps_NNNNNNNNN.posa (written atomically); returns its path.
  std::filesystem::path save_snapshot(const io::Checkpoint& checkpoint, long total_steps) const;
  // With the tensorboard setting, DIR/tb's event file (a new one per
  // start): the config as text, and every numeric column of each logged
  // row as a scalar at step total_steps. Null otherwise.
  [[nodiscard]] io::EventWriter* tensorboard() const { return tensorboard_.get(); }

 private:
  explicit RunDirectory(std::filesystem::path dir)
      : dir_(std::move(dir)), lock_(std::make_unique<io::DirectoryLock>(dir_)) {}
  std::filesystem::path dir_;
  std::unique_ptr<io::DirectoryLock> lock_;
  std::unique_ptr<io::ProgressLog> progress_;
  std::unique_ptr<io::EventWriter> tensorboard_;
};

// Checks the logs of the run of `spec` in `dir` against its checkpoint at
// `iteration`: progress.csv, and eval.csv when the run evaluates
// (io::resumable_rows, whose Error names the file and the first bad row).
void check_logs(const std::filesystem::path& dir, const RunSpec& spec, long iteration);

// Every value of `row` (under `columns`) that is a finite number, as a
// scalar of `writer` at `step`.
void log_scalars(io::EventWriter& writer, const std::vector<std::string>& columns,
                 const std::vector<std::string>& row, long step);

// The change a resume makes to the run's own specification, from the
// settings a caller asked for: `asked` holds them, `given` names those the
// caller set (the command line's flags, Python's keywords). Those that may
// change on resume (may_change_on_resume) are applied; any other must
// equal the run's, else an Error naming it as `name_of` writes a setting
// (its flag, --steps, by default) and the run's value: a resumed run keeps
// its settings. Plugin paths and file options compare as the run records
// them (absolute).
std::function<void(RunSpec&)> resume_changes(
    const RunSpec& asked, const std::set<std::string>& given,
    const std::function<std::string(const Setting&)>& name_of = nullptr);

// The trainer of the run saved in `dir`: rank 0 reads its checkpoint and
// broadcasts it (a collective; every rank passes the same dir). With
// `make_env`, the environments are made by it (as the run's were);
// `amend` as for Trainer::from_checkpoint.
std::unique_ptr<Trainer> resume_trainer(const std::filesystem::path& dir, dist::Communicator& comm,
                                        env::EnvFactory make_env = nullptr,
                                        const std::function<void(RunSpec&)>& amend = nullptr);

}  // namespace posa::algo
