#include "posa/analysis/runs.hpp"

#include <cmath>
#include <cstdlib>
#include <fstream>

#include "posa/core/error.hpp"

namespace posa::analysis {

namespace fs = std::filesystem;

std::vector<std::string> split_csv_record(const std::string& line) {
  std::vector<std::string> fields(1);
  bool quoted = false;
  for (std::size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
        fields.back() += '"';
        ++i;
      } else if (c == '"') {
        quoted = false;
      } else {
        fields.back() += c;
      }
    } else if (c == '"') {
      quoted = true;
    } else if (c == ',') {
      fields.emplace_back();
    } else if (c != '\r') {
      fields.back() += c;
    }
  }
  POSA_REQUIRE(!quoted, "CSV record with an unterminated quote: " + line);
  return fields;
}

std::size_t Progress::rows() const {
  return columns.empty() ? 0 : columns.begin()->second.size();
}

const std::vector<double>& Progress::column(const std::string& name) const {
  const auto it = columns.find(name);
  if (it == columns.end()) {
    std::string known;
    for (const auto& h : header) known += (known.empty() ? "" : ", ") + h;
    throw Error(path.string() + ": no column '" + name + "' (columns: " + known + ")");
  }
  return it->second;
}

namespace {

double to_number(const std::string& field) {
  if (field.empty()) return std::nan("");
  char* end = nullptr;
  const double v = std::strtod(field.c_str(), &end);
  return end == field.c_str() + field.size() ? v : std::nan("");
}

}  // namespace

std::string table_of(const std::string& column) {
  return column.rfind("eval_", 0) == 0 ? "eval.csv" : "progress.csv";
}

Progress read_progress(const fs::path& run_dir, const std::string& file) {
  Progress p;
  p.path = run_dir / file;
  std::ifstream in(p.path);
  POSA_REQUIRE(in.good(), p.path.string() + ": cannot open (is " + run_dir.string() + " a run?)");
  std::string line;
  POSA_REQUIRE(static_cast<bool>(std::getline(in, line)), p.path.string() + ": empty file");
  p.header = split_csv_record(line);
  for (const auto& h : p.header) p.columns[h];
  long number = 1;
  while (std::getline(in, line)) {
    ++number;
    if (line.empty()) continue;
    const auto fields = split_csv_record(line);
    POSA_REQUIRE(fields.size() == p.header.size(),
                 p.path.string() + ": line " + std::to_string(number) + " has " +
                     std::to_string(fields.size()) + " fields, the header " +
                     std::to_string(p.header.size()));
    for (std::size_t i = 0; i < fields.size(); ++i)
      p.columns[p.header[i]].push_back(to_number(fields[i]));
  }
  return p;
}

RunSummary summarize_run(const Progress& progress, double final_fraction) {
  const auto& steps = progress.column("total_steps");
  const auto& ret = progress.column("episode_return_mean");
  const auto& eps = progress.column("episodes");
  POSA_REQUIRE(!steps.empty(), progress.path.string() + ": no iterations yet");
  RunSummary s{};
  s.total_steps = static_cast<long>(steps.back());
  const double final_from = (1.0 - final_fraction) * steps.back();
  double w_all = 0, sum_all = 0, w_final = 0, sum_final = 0;
  for (std::size_t i = 0; i < steps.size(); ++i) {
    if (std::isnan(ret[i]) || !(eps[i] > 0)) continue;
    w_all += eps[i];
    sum_all += eps[i] * ret[i];
    // An iteration belongs to the last fraction if its steps end there;
    // the first iteration that does straddles the boundary and counts.
    const double start = i == 0 ? 0.0 : steps[i - 1];
    if (steps[i] > final_from || start >= final_from) {
      w_final += eps[i];
      sum_final += eps[i] * ret[i];
    }
  }
  s.episodes = static_cast<long>(w_all);
  s.auc_return = w_all > 0 ? sum_all / w_all : std::nan("");
  s.final_return = w_final > 0 ? sum_final / w_final : std::nan("");
  return s;
}

double student_t975(int dof) {
  POSA_REQUIRE(dof >= 1, "Student t needs at least one degree of freedom");
  // Two-sided 95% quantiles, dof 1..30 (standard tables); beyond 30 the
  // normal approximation with the first correction term.
  static const double table[] = {12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306,
                                 2.262,  2.228, 2.201, 2.179, 2.160, 2.145, 2.131, 2.120,
                                 2.110,  2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
                                 2.060,  2.056, 2.052, 2.048, 2.045, 2.042};
  if (dof <= 30) return table[dof - 1];
  const double z = 1.959964;
  return z + (z * z * z + z) / (4.0 * dof);
}

MeanInterval mean_ci95(const std::vector<double>& values) {
  POSA_REQUIRE(!values.empty(), "a confidence interval of no values");
  const auto n = static_cast<double>(values.size());
  double mean = 0;
  for (double v : values) mean += v;
  mean /= n;
  if (values.size() == 1) return {mean, mean, mean};
  double ss = 0;
  for (double v : values) ss += (v - mean) * (v - mean);
  const double half =
      student_t975(static_cast<int>(values.size()) - 1) * std::sqrt(ss / (n - 1.0) / n);
  return {mean, mean - half, mean + half};
}

}  // namespace posa::analysis
