#pragma once
// Reading finished (or running) training runs back: a run's progress.csv as
// columns, the summary figures of one run (final and area-under-curve
// return), and confidence intervals over seeds. Used by `posa compare` and
// `posa plot`.

#include <filesystem>
#include <map>
#include <string>
#include <vector>

namespace posa::analysis {

// One CSV record split into fields: RFC 4180 quoting ("a,b" and "" for a
// quote inside a quoted field). An unterminated quote is an Error.
std::vector<std::string> split_csv_record(const std::string& line);

// A run's progress.csv: the header and, per column, one value per row
// (NaN for an empty or non-numeric field).
struct Progress {
  std::vector<std::string> header;
  std::map<std::string, std::vector<double>> columns;
  [[nodiscard]] std::size_t rows() const;
  // The column's values; an Error naming the file's columns if absent.
  [[nodiscard]] const std::vector<double>& column(const std::string& name) const;
  std::filesystem::path path;
};

// Reads DIR/progress.csv, or another table of the run such as eval.csv
// (an Error when missing, empty or ragged).
Progress read_progress(const std::filesystem::path& run_dir,
                       const std::string& file = "progress.csv");
// The table a column lives in: eval.csv for the evaluation columns
// (eval_return_mean, ...), progress.csv otherwise.
std::string table_of(const std::string& column);

// The figures `posa compare` reports for one run, from its iterations'
// mean episode returns weighted by the number of episodes that ended in
// each iteration (iterations without a finished episode carry no weight).
struct RunSummary {
  double final_return;  // over the iterations of the last 10% of the run's steps
  double auc_return;    // over all iterations: the mean height of the learning curve
  long total_steps;
  long episodes;
};
RunSummary summarize_run(const Progress& progress, double final_fraction = 0.1);

// Mean and two-sided 95% Student-t interval of values (n >= 1; for n = 1
// the interval is the single value).
struct MeanInterval {
  double mean, lo, hi;
};
MeanInterval mean_ci95(const std::vector<double>& values);

// The 0.975 quantile of Student's t with `dof` degrees of freedom (dof >= 1).
double student_t975(int dof);

}  // namespace posa::analysis
