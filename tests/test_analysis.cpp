// Reading runs back (analysis/runs): CSV records, progress files, the
// final and AUC figures of a run, and Student-t intervals, each against
// values worked out by hand.

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "posa/analysis/runs.hpp"
#include "posa/core/error.hpp"

namespace posa::analysis {
namespace {

namespace fs = std::filesystem;

fs::path write_run(const std::string& name, const std::string& csv) {
  const fs::path d =
      fs::temp_directory_path() / ("posa-analysis-" + name + "-" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  std::ofstream(d / "progress.csv") << csv;
  return d;
}

TEST(SplitCsvRecord, HandlesQuotesAndEmptyFields) {
  EXPECT_EQ(split_csv_record("a,b,,c"), (std::vector<std::string>{"a", "b", "", "c"}));
  EXPECT_EQ(split_csv_record("1,\"0,5|1,2\",x"), (std::vector<std::string>{"1", "0,5|1,2", "x"}));
  EXPECT_EQ(split_csv_record("\"say \"\"hi\"\"\",2\r"),
            (std::vector<std::string>{"say \"hi\"", "2"}));
  EXPECT_EQ(split_csv_record(""), (std::vector<std::string>{""}));
  EXPECT_THROW(split_csv_record("1,\"open"), Error);
}

TEST(ReadProgress, ParsesColumnsAndRejectsRaggedRows) {
  const fs::path d = write_run("parse",
                               "total_steps,episode_return_mean,partition\n"
                               "100,1.5,\"0,1|2\"\n200,,\"0|1|2\"\n");
  const Progress p = read_progress(d);
  ASSERT_EQ(p.rows(), 2u);
  EXPECT_EQ(p.column("total_steps")[1], 200.0);
  EXPECT_EQ(p.column("episode_return_mean")[0], 1.5);
  EXPECT_TRUE(std::isnan(p.column("episode_return_mean")[1]));
  try {
    (void)p.column("loss");
    FAIL() << "an unknown column was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("total_steps, episode_return_mean"), std::string::npos)
        << e.what();
  }
  const fs::path bad = write_run("ragged", "a,b\n1,2\n3\n");
  try {
    read_progress(bad);
    FAIL() << "a ragged file was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("line 3"), std::string::npos) << e.what();
  }
  EXPECT_THROW(read_progress(fs::temp_directory_path() / "posa-no-such-run"), Error);
}

// Ten iterations of 100 steps; the last 10% of 1000 steps is iteration 10
// alone (steps 900-1000). Returns r_i = i with i episodes each, except an
// iteration without episodes (weight 0).
TEST(SummarizeRun, WeighsIterationsByTheirEpisodes) {
  std::string csv = "iteration,total_steps,episode_return_mean,episodes\n";
  for (int i = 1; i <= 10; ++i) {
    if (i == 4) {
      csv += "4,400,,0\n";
    } else {
      csv += std::to_string(i) + "," + std::to_string(100 * i) + "," + std::to_string(i) + "," +
             std::to_string(i) + "\n";
    }
  }
  const RunSummary s = summarize_run(read_progress(write_run("summary", csv)));
  // AUC: sum i^2 / sum i over i != 4 = (385 - 16) / (55 - 4).
  EXPECT_DOUBLE_EQ(s.auc_return, 369.0 / 51.0);
  EXPECT_DOUBLE_EQ(s.final_return, 10.0);
  EXPECT_EQ(s.total_steps, 1000);
  EXPECT_EQ(s.episodes, 51);
  // The last 30%: iterations 8, 9, 10.
  EXPECT_DOUBLE_EQ(summarize_run(read_progress(write_run("summary", csv)), 0.3).final_return,
                   (64.0 + 81.0 + 100.0) / 27.0);
}

TEST(MeanCi95, MatchesTheStudentTInterval) {
  const MeanInterval one = mean_ci95({4.0});
  EXPECT_EQ(one.mean, 4.0);
  EXPECT_EQ(one.lo, 4.0);
  EXPECT_EQ(one.hi, 4.0);
  // {1, 2, 3}: mean 2, s = 1, half width t(2) / sqrt(3) = 4.303 / 1.7321.
  const MeanInterval three = mean_ci95({1.0, 2.0, 3.0});
  EXPECT_DOUBLE_EQ(three.mean, 2.0);
  EXPECT_NEAR(three.hi - 2.0, 4.303 / std::sqrt(3.0), 1e-12);
  EXPECT_NEAR(2.0 - three.lo, 4.303 / std::sqrt(3.0), 1e-12);
  EXPECT_THROW(mean_ci95({}), Error);
  EXPECT_DOUBLE_EQ(student_t975(1), 12.706);
  EXPECT_DOUBLE_EQ(student_t975(4), 2.776);
  EXPECT_NEAR(student_t975(40), 2.021, 2e-3);
  EXPECT_NEAR(student_t975(1000), 1.962, 1e-3);
  EXPECT_THROW(student_t975(0), Error);
}

}  // namespace
}  // namespace posa::analysis
