#pragma once
// progress.csv (and eval.csv): one row per iteration, flushed as it is
// written, so a crash loses no completed row. A resumed log is checked
// against the checkpoint it continues: the figures later read from it
// (plots, a comparison's final and AUC returns) must come from every
// iteration that ran, and a past iteration's row cannot be rebuilt from a
// checkpoint, so a log that lost rows is an error, not carried on.

#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

namespace posa::io {

// The rows of `path` a run resuming after iteration `after` keeps, header
// first. every == 0: rows 1 to `after`, each complete and in order.
// every > 0 (evaluations): complete rows in increasing order, among them
// every multiple of `every` below `after` (a run's end, and the
// evaluation after the checkpoint that a crash may have cut off, may or
// may not have their row). Rows after `after` are
// not kept (they will be produced again). An Error naming the file and the
// first bad row otherwise, or when the file is missing but rows are due.
std::string resumable_rows(const std::filesystem::path& path,
                           const std::vector<std::string>& columns, long after, long every = 0);

class ProgressLog {
 public:
  // Creates `path` with a header row, or, when `resume_after` >= 0, keeps
  // resumable_rows(path, columns, resume_after, every) and appends after
  // them.
  ProgressLog(const std::filesystem::path& path, std::vector<std::string> columns,
              long resume_after = -1, long every = 0);
  ~ProgressLog();
  ProgressLog(const ProgressLog&) = delete;
  ProgressLog& operator=(const ProgressLog&) = delete;

  // Values in column order, already formatted.
  void write_row(const std::vector<std::string>& values);

 private:
  std::filesystem::path path_;
  std::vector<std::string> columns_;
  std::FILE* file_ = nullptr;
};

}  // namespace posa::io
