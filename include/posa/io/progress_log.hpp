#pragma once
// progress.csv: one row per iteration, flushed as it is written, so a crash
// loses no completed row.

#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

namespace posa::io {

class ProgressLog {
 public:
  // Creates `path` with a header row, or, when `resume_after` >= 0, keeps
  // the existing rows whose first column (the iteration) is at most
  // `resume_after` and appends after them (rows a crashed run wrote after
  // its last checkpoint are dropped, since they will be produced again).
  ProgressLog(const std::filesystem::path& path, std::vector<std::string> columns,
              long resume_after = -1);
  ~ProgressLog();
  ProgressLog(const ProgressLog&) = delete;
  ProgressLog& operator=(const ProgressLog&) = delete;

  // Values in column order, already formatted.
  void write_row(const std::vector<std::string>& values);

 private:
  std::vector<std::string> columns_;
  std::FILE* file_ = nullptr;
};

}  // namespace posa::io
