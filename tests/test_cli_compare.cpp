// posa compare and posa plot through the command line: a small compare on
// the quadratic task, its summary against the runs' own progress files,
// resumption, and the errors.

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "cli_runner.hpp"
#include "posa/algo/spec.hpp"
#include "posa/analysis/runs.hpp"
#include "setting_values.hpp"

namespace posa {
namespace {

namespace fs = std::filesystem;
using testing::run_cli;

using testing::fresh_dir;

bool is_png(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  char magic[8] = {};
  in.read(magic, 8);
  return in.good() && std::string(magic, 8) == "\x89PNG\r\n\x1a\n";
}

std::size_t line_count(const fs::path& p) {
  std::ifstream in(p);
  std::size_t n = 0;
  for (std::string line; std::getline(in, line);) ++n;
  return n;
}

const std::string kCompare =
    "compare --env Quadratic-m4-k2 --estimators ppo,asdg --seeds 3,5 --steps 6144 --out ";

TEST(CliCompare, SummarisesEveryRunAndResumesWithoutRedoingThem) {
  const fs::path d = fresh_dir("compare-small");
  const auto r = run_cli(kCompare + d.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("final return [95% CI]"), std::string::npos) << r.output;
  EXPECT_TRUE(is_png(d / "curves.png"));

  std::ifstream in(d / "summary.json");
  const auto j = nlohmann::json::parse(in);
  EXPECT_EQ(j["env"], "Quadratic-m4-k2");
  EXPECT_EQ(j["steps"], 6144);
  ASSERT_EQ(j["estimators"].size(), 2u);
  for (const auto& e : j["estimators"]) {
    EXPECT_EQ(e["seeds"], nlohmann::json({3, 5}));
    std::vector<double> finals;
    for (int seed : {3, 5}) {
      const fs::path run = d / e["name"].get<std::string>() / ("seed" + std::to_string(seed));
      finals.push_back(analysis::summarize_run(analysis::read_progress(run)).final_return);
      EXPECT_EQ(line_count(run / "progress.csv"), 4u);  // header + 3 iterations of 2048
    }
    const analysis::MeanInterval m = analysis::mean_ci95(finals);
    EXPECT_DOUBLE_EQ(e["final_mean"].get<double>(), m.mean);
    EXPECT_DOUBLE_EQ(e["final_ci95"][0].get<double>(), m.lo);
    EXPECT_DOUBLE_EQ(e["final_ci95"][1].get<double>(), m.hi);
    EXPECT_LE(e["auc_ci95"][0].get<double>(), e["auc_mean"].get<double>());
    EXPECT_GE(e["auc_ci95"][1].get<double>(), e["auc_mean"].get<double>());
  }

  // Again: nothing to run, the same summary.
  const auto again = run_cli(kCompare + d.string());
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_NE(again.output.find("4 complete, 0 to run"), std::string::npos) << again.output;
  EXPECT_EQ(again.output.find("started"), std::string::npos) << again.output;

  // A run whose log lost rows its checkpoint covers is run again.
  const fs::path cut = d / "asdg" / "seed5";
  fs::remove(cut / "progress.csv");
  const auto redone = run_cli(kCompare + d.string());
  ASSERT_EQ(redone.exit_code, 0) << redone.output;
  EXPECT_NE(redone.output.find("3 complete, 1 to run"), std::string::npos) << redone.output;
  EXPECT_EQ(redone.output.find("resuming"), std::string::npos) << redone.output;
  EXPECT_EQ(line_count(cut / "progress.csv"), 4u);

  // The same directory for another compare is refused, naming the run.
  const auto other = run_cli(
      "compare --env Quadratic-m4-k2 --estimators ppo --seeds 3 --steps 4096 --out " + d.string());
  EXPECT_NE(other.exit_code, 0);
  EXPECT_NE(other.output.find("not of this compare"), std::string::npos) << other.output;

  // posa plot on the compare directory, and on one metric it lacks.
  const fs::path png = d / "entropy.png";
  const auto plot = run_cli("plot " + d.string() + " -o " + png.string() + " --metric entropy");
  ASSERT_EQ(plot.exit_code, 0) << plot.output;
  EXPECT_TRUE(is_png(png));
  EXPECT_NE(plot.output.find("4 runs"), std::string::npos) << plot.output;
  const auto bad_metric = run_cli("plot " + d.string() + " -o " + png.string() + " --metric nope");
  EXPECT_NE(bad_metric.exit_code, 0);
  EXPECT_NE(bad_metric.output.find("no column 'nope'"), std::string::npos) << bad_metric.output;
}

// Ctrl-C stops every run at a checkpoint (exit 130); the same command
// then resumes them and finishes.
TEST(CliCompare, InterruptedCompareResumes) {
  const fs::path d = fresh_dir("compare-interrupt");
  fs::create_directories(d);
  const fs::path cfg = d / "small.toml";
  std::ofstream(cfg) << "envs = 2\nsteps-per-iteration = 512\nminibatches = 8\nepochs = 4\n"
                        "checkpoint-every = 1\ncheckpoint-seconds = 0\n";
  const std::string args =
      "compare --env Hopper-v4 --estimators ppo --seeds 1,2 --steps 16384 "
      "--train-config " +
      cfg.string() + " --out " + (d / "cmp").string();
  // Interrupted once both runs have logged (and checkpointed) three
  // iterations, however slow the machine.
  const fs::path cmp = d / "cmp";
  const auto cut = testing::run_cli_interrupted(args,
                                                {(cmp / "ppo" / "seed1" / "progress.csv").string(),
                                                 (cmp / "ppo" / "seed2" / "progress.csv").string()},
                                                4);
  ASSERT_EQ(cut.exit_code, 130) << cut.output;
  EXPECT_NE(cut.output.find("run the same command again"), std::string::npos) << cut.output;
  const auto rest = run_cli(args);
  ASSERT_EQ(rest.exit_code, 0) << rest.output;
  EXPECT_NE(rest.output.find("(resuming)"), std::string::npos) << rest.output;
  for (const char* seed : {"seed1", "seed2"})
    EXPECT_EQ(line_count(d / "cmp" / "ppo" / seed / "progress.csv"), 33u) << seed;
}

// An arm with its own train settings: its directory, its config and its
// name in the summary; a run made with other settings is not reused.
TEST(CliCompare, ArmsCarryTheirOwnTrainSettings) {
  const fs::path d = fresh_dir("compare-arms");
  const std::string args =
      "compare --env Quadratic-m4-k2 --estimators ppo,ppo:epochs=1:clip=0.1 --seeds 2 --steps "
      "2048 --out " +
      d.string();
  const auto r = run_cli(args);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const fs::path arm = d / "ppo_epochs-1_clip-0.1" / "seed2";
  std::ifstream cfg(arm / "config.json");
  const auto c = nlohmann::json::parse(cfg);
  EXPECT_EQ(c["epochs"], 1);
  EXPECT_DOUBLE_EQ(c["clip"].get<double>(), 0.1);
  std::ifstream plain_cfg(d / "ppo" / "seed2" / "config.json");
  EXPECT_EQ(nlohmann::json::parse(plain_cfg)["epochs"], 10);
  std::ifstream in(d / "summary.json");
  const auto j = nlohmann::json::parse(in);
  ASSERT_EQ(j["estimators"].size(), 2u);
  EXPECT_EQ(j["estimators"][1]["name"], "ppo:epochs=1:clip=0.1");
  // The same arm name with another value finds a run made differently.
  fs::rename(arm.parent_path(), d / "ppo_epochs-2_clip-0.1");
  const auto other = run_cli(
      "compare --env Quadratic-m4-k2 --estimators ppo:epochs=2:clip=0.1 --seeds 2 --steps 2048 "
      "--out " +
      d.string());
  EXPECT_NE(other.exit_code, 0);
  EXPECT_NE(other.output.find("not of this compare"), std::string::npos) << other.output;
}

// Two values of a setting: one for the arm, without a comma (the arm list
// is comma-separated), and another for the existing run.
std::pair<std::string, std::string> arm_and_other(const algo::Setting& s) {
  const auto& [first, second] = testing::two_values().at(std::string(s.name));
  if (first.find(',') != std::string::npos) return {second, first};
  return {first, second};
}

// An existing run is reused only if it was made with every setting the
// compare would give it: one that differs in any one setting is refused,
// naming the setting.
TEST(CliCompare, ChecksEverySettingOfAnExistingRun) {
  const fs::path d = fresh_dir("compare-every");
  int checked = 0;
  for (const algo::Setting& s : algo::settings()) {
    for (const char* own : {"env", "env_arg", "env_plugin", "estimator", "seed", "steps", "threads",
                            "checkpoint_every", "checkpoint_seconds", "snapshot_every"})
      if (s.name == own) goto next;
    {
      const auto [value, other] = arm_and_other(s);
      // An arm must be a run that can start (compare checks it first):
      // a return target needs evaluations, a KL target no annealing.
      const bool needs_eval = s.name == "stop_at_return";
      const bool needs_constant_lr = s.name == "kl_target";
      const std::string arm = "ppo:" + std::string(s.name) + "=" + value +
                              (needs_eval ? ":eval_every=1" : "") +
                              (needs_constant_lr ? ":anneal_lr=false" : "");
      algo::RunSpec run;
      run.env = "Quadratic-m4-k2";
      run.seed = 2;
      run.steps = 2048;
      if (needs_eval) run.eval_every = 1;
      if (needs_constant_lr) run.anneal_lr = false;
      s.set(run, other);
      std::string dir_name = arm;
      for (char& c : dir_name) c = c == ':' ? '_' : c == '=' ? '-' : c;
      fs::create_directories(d / dir_name / "seed2");
      std::ofstream(d / dir_name / "seed2" / "config.json") << nlohmann::json(run).dump();
      const auto r = run_cli("compare --env Quadratic-m4-k2 --estimators " + arm +
                             " --seeds 2 --steps 2048 --out " + d.string());
      EXPECT_NE(r.exit_code, 0) << arm;
      EXPECT_NE(r.output.find("its " + std::string(s.name) + " is " + s.text(run) + ", not "),
                std::string::npos)
          << arm << "\n"
          << r.output;
      ++checked;
    }
  next:;
  }
  EXPECT_GE(checked, 40);
  // The settings posa compare gives every run itself.
  algo::RunSpec run;
  run.env = "Quadratic-m4-k2";
  run.seed = 2;
  run.steps = 4096;
  fs::create_directories(d / "ppo" / "seed2");
  std::ofstream(d / "ppo" / "seed2" / "config.json") << nlohmann::json(run).dump();
  const auto r = run_cli(
      "compare --env Quadratic-m4-k2 --estimators ppo --seeds 2 --steps 2048 "
      "--out " +
      d.string());
  EXPECT_NE(r.output.find("its steps is 4096, not 2048"), std::string::npos) << r.output;
  fs::remove_all(d);
}

TEST(CliCompare, BadInputGetsOneClearLine) {
  const fs::path d = fresh_dir("compare-bad");
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"compare --env Nowhere-v0 --steps 100 --out " + d.string(), "Nowhere-v0"},
      {"compare --env Quadratic-m4-k2 --estimators ppo,reinforce --steps 100 --out " + d.string(),
       "reinforce"},
      {"compare --env Quadratic-m4-k2 --steps 100", "--out"},
      {"compare --env Quadratic-m4-k2 --estimators ppo:epochs --steps 100 --out " + d.string(),
       "not key=value"},
      {"compare --env Quadratic-m4-k2 --estimators ppo:seed=4 --steps 100 --out " + d.string(),
       "set by posa compare"},
      {"compare --env Quadratic-m4-k2 --estimators ppo,ppo --steps 100 --out " + d.string(),
       "listed twice"},
      {"compare --env Quadratic-m4-k2 --steps 100 --out " + d.string() +
           " --train-config /nonexistent.toml",
       "/nonexistent.toml"},
      {"compare --env Quadratic-m4-k2 --seeds 1,2,1 --steps 100 --out " + d.string(),
       "--seeds: 1 is listed twice"},
      {"compare --env Quadratic-m4-k2 --estimators ppo,ppo:clip=0.2 --steps 100 --out " +
           d.string(),
       "--estimators: 'ppo' and 'ppo:clip=0.2' are the same run (the same settings)"},
      // Every arm is checked as its run will be before any run starts.
      {"compare --env Quadratic-m4-k2 --estimators ppo,asdg:minibatches=5000 --steps 100 --out " +
           d.string(),
       "--estimators 'asdg:minibatches=5000': minibatches (5000) must be at most the batch"},
      {"plot " + d.string() + "-missing -o x.png", "not a directory"},
  };
  for (const auto& [args, needle] : cases) {
    const auto r = run_cli(args);
    EXPECT_NE(r.exit_code, 0) << args;
    EXPECT_NE(r.output.find(needle), std::string::npos) << args << "\n" << r.output;
  }
  EXPECT_FALSE(fs::exists(d / "ppo")) << "a run started before every arm was checked";
}

// A plot that fails (here: no gnuplot on the PATH) leaves the summary
// complete and no curves.png, empty or partial.
TEST(CliCompare, AFailingPlotKeepsTheSummaryAndLeavesNoPng) {
  const fs::path d = fresh_dir("compare-noplot");
  const auto r = run_cli(
      "compare --env Quadratic-m4-k2 --estimators ppo --seeds 1 --steps 2048 --out " + d.string(),
      "PATH=/nonexistent");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("posa compare: warning: no curves.png: gnuplot not found"),
            std::string::npos)
      << r.output;
  EXPECT_TRUE(fs::exists(d / "summary.json"));
  for (const auto& entry : fs::directory_iterator(d))
    EXPECT_EQ(entry.path().filename().string().find("png"), std::string::npos) << entry.path();
  EXPECT_FALSE(fs::exists(d / "curves.png"));
  fs::remove_all(d);
}

}  // namespace
}  // namespace posa
