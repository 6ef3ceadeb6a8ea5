#pragma once
// Golden runs (data/golden/cases.txt): progress files and checkpoints made
// by an earlier build of posa, which later builds must reproduce exactly.
//
// Floating-point results depend on the instructions the compiler chose, so
// golden files are kept per build: data/golden/<fingerprint>/, the
// fingerprint naming the compiler and the instruction set it targeted. A
// build without golden files of its own skips these tests (and says so).
// `POSA_GOLDEN_WRITE=1` makes the tests write the files of their build
// instead of comparing: only for a deliberate numerical change, in a
// commit of its own.

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "posa/analysis/runs.hpp"

namespace posa::testing {

inline std::string build_fingerprint() {
  std::string isa = "x86-64";
#if defined(__AVX512F__)
  isa = "avx512";
#elif defined(__AVX2__)
  isa = "avx2";
#elif defined(__AVX__)
  isa = "avx";
#elif !defined(__x86_64__)
  isa = "other";
#endif
#if defined(__FMA__)
  isa += "-fma";
#endif
#if defined(__clang__)
  const std::string compiler = "clang-" + std::to_string(__clang_major__);
#elif defined(__GNUC__)
  const std::string compiler = "gcc-" + std::to_string(__GNUC__);
#else
  const std::string compiler = "cc";
#endif
  return compiler + "-" + isa;
}

inline std::filesystem::path golden_root() {
  return std::filesystem::path(POSA_TEST_DATA_DIR) / "golden";
}

inline std::filesystem::path golden_dir() {
  return golden_root() / build_fingerprint();
}

inline bool golden_write_mode() {
  const char* v = std::getenv("POSA_GOLDEN_WRITE");
  return v != nullptr && std::string(v) == "1";
}

struct GoldenCase {
  std::string name;
  int ranks = 1;
  std::string args;  // of posa train, without --out
};

inline void PrintTo(const GoldenCase& c, std::ostream* os) {
  *os << c.name;
}

inline std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return "";
  return s.substr(b, s.find_last_not_of(" \t") - b + 1);
}

inline std::vector<GoldenCase> golden_cases(int ranks) {
  std::ifstream in(golden_root() / "cases.txt");
  std::vector<GoldenCase> out;
  std::string line;
  while (std::getline(in, line)) {
    if (trim(line).empty() || trim(line)[0] == '#') continue;
    const auto a = line.find('|'), b = line.find('|', a + 1);
    GoldenCase c{trim(line.substr(0, a)), std::stoi(trim(line.substr(a + 1, b - a - 1))),
                 trim(line.substr(b + 1))};
    if (c.ranks == ranks) out.push_back(c);
  }
  return out;
}

inline GoldenCase golden_case(const std::string& name) {
  for (int ranks : {1, 2})
    for (const auto& c : golden_cases(ranks))
      if (c.name == name) return c;
  ADD_FAILURE() << "no golden case " << name;
  return {};
}

// The rows of a progress.csv as fields, the timing columns (wall_s, sps)
// blanked; rows after the header whose iteration is below `first` dropped.
inline std::vector<std::vector<std::string>> progress_fields(const std::filesystem::path& csv,
                                                             long first = 0) {
  std::ifstream in(csv);
  std::vector<std::vector<std::string>> rows;
  std::string line;
  std::vector<std::string> header;
  while (std::getline(in, line)) {
    auto fields = analysis::split_csv_record(line);
    if (header.empty()) {
      header = fields;
    } else if (std::stol(fields.at(0)) < first) {
      continue;
    }
    for (size_t i = 0; i < fields.size() && i < header.size(); ++i)
      if (header[i] == "wall_s" || header[i] == "sps") fields[i].clear();
    rows.push_back(fields);
  }
  return rows;
}

// Empty when `actual` holds the golden rows (those from iteration `first`
// on); otherwise the first difference, named by row and column.
inline std::string compare_with_golden(const std::filesystem::path& actual,
                                       const std::filesystem::path& golden, long first = 0) {
  if (!std::filesystem::exists(actual)) return actual.string() + " is missing";
  const auto a = progress_fields(actual, first), g = progress_fields(golden, first);
  if (g.empty()) return golden.string() + " is empty or missing";
  if (a.size() != g.size())
    return std::to_string(a.size()) + " rows, the golden file has " + std::to_string(g.size());
  for (size_t r = 0; r < g.size(); ++r) {
    if (a[r].size() != g[r].size())
      return "row " + std::to_string(r) + " has " + std::to_string(a[r].size()) + " fields, not " +
             std::to_string(g[r].size());
    for (size_t c = 0; c < g[r].size(); ++c)
      if (a[r][c] != g[r][c])
        return "row " + std::to_string(r) + ", column " + g[0][c] + ": " + a[r][c] + ", golden " +
               g[r][c];
  }
  return "";
}

// Skips the calling test when this build has no golden files (outside
// write mode).
#define POSA_REQUIRE_GOLDEN_FILES()                                                               \
  do {                                                                                            \
    if (!::posa::testing::golden_write_mode() &&                                                  \
        !std::filesystem::exists(::posa::testing::golden_dir()))                                  \
      GTEST_SKIP() << "no golden files for this build (" << ::posa::testing::golden_dir() << ")"; \
  } while (0)

}  // namespace posa::testing
