// Same seed, same run, across changes of posa's code: every golden case of
// one process (data/golden/cases.txt) must reproduce its progress.csv
// column by column, and checkpoints written by the build that made the
// golden files must load and continue to the same rows.

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "cli_runner.hpp"
#include "golden.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/io/checkpoint.hpp"

namespace posa {
namespace {

namespace fs = std::filesystem;
using testing::GoldenCase;

std::string test_name(const ::testing::TestParamInfo<GoldenCase>& info) {
  std::string s = info.param.name;
  for (char& c : s)
    if (c == '-') c = '_';
  return s;
}

class GoldenProgress : public ::testing::TestWithParam<GoldenCase> {};

TEST_P(GoldenProgress, SameSeedSameProgressFile) {
  POSA_REQUIRE_GOLDEN_FILES();
  const GoldenCase& c = GetParam();
  const fs::path dir = testing::fresh_dir("golden-" + c.name);
  const auto run = testing::run_cli("train " + c.args + " --quiet --out " + dir.string());
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const fs::path golden = testing::golden_dir() / (c.name + ".csv");
  if (testing::golden_write_mode()) {
    fs::create_directories(golden.parent_path());
    fs::copy_file(dir / "progress.csv", golden, fs::copy_options::overwrite_existing);
  } else {
    EXPECT_EQ(testing::compare_with_golden(dir / "progress.csv", golden), "") << c.name;
  }
  fs::remove_all(dir);
}

INSTANTIATE_TEST_SUITE_P(Golden, GoldenProgress, ::testing::ValuesIn(testing::golden_cases(1)),
                         test_name);

// The settings of a golden case as a RunSpec, to write their checkpoints
// through the library.
algo::RunSpec spec_of(const GoldenCase& c) {
  algo::RunSpec spec;
  std::istringstream in(c.args);
  std::string flag, value;
  while (in >> flag >> value) algo::set_setting(spec, flag.substr(2), value);
  return spec;
}

class GoldenCheckpoint : public ::testing::TestWithParam<GoldenCase> {};

// A checkpoint of iteration 2, written by the build of the golden files,
// resumes to the golden rows 3 onwards.
TEST_P(GoldenCheckpoint, OldCheckpointResumesToTheGoldenRows) {
  POSA_REQUIRE_GOLDEN_FILES();
  const GoldenCase& c = GetParam();
  const fs::path saved = testing::golden_dir() / (c.name + ".iteration2.posa");
  if (testing::golden_write_mode()) {
    algo::Trainer t(spec_of(c));
    t.iterate();
    t.iterate();
    t.checkpoint().write(saved);
    return;
  }
  const fs::path dir = testing::fresh_dir("golden-ck-" + c.name);
  fs::create_directories(dir);
  fs::copy_file(saved, dir / "checkpoint.posa");
  // A resume needs the log's rows up to the checkpoint: the golden ones.
  {
    std::ifstream golden(testing::golden_dir() / (c.name + ".csv"));
    std::ofstream log(dir / "progress.csv");
    std::string line;
    for (int i = 0; i < 3 && std::getline(golden, line); ++i) log << line << '\n';
  }
  const auto run = testing::run_cli("train --quiet --resume " + dir.string());
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_EQ(testing::compare_with_golden(dir / "progress.csv",
                                         testing::golden_dir() / (c.name + ".csv"), 3),
            "")
      << c.name;
  fs::remove_all(dir);
}

INSTANTIATE_TEST_SUITE_P(Golden, GoldenCheckpoint,
                         ::testing::Values(testing::golden_case("hopper-asdg"),
                                           testing::golden_case("quadratic-gadb")),
                         test_name);

}  // namespace
}  // namespace posa
