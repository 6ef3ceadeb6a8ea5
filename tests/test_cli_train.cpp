// posa train / eval / envs / bench through the command line.

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli_runner.hpp"

namespace posa {
namespace {

namespace fs = std::filesystem;
using testing::run_cli;

using testing::fresh_dir;

std::vector<std::string> read_lines(const fs::path& p) {
  std::ifstream in(p);
  std::vector<std::string> out;
  for (std::string line; std::getline(in, line);) out.push_back(line);
  return out;
}

const std::string kSmall =
    "--env Quadratic-m4-k2 --envs 2 --threads 2 --steps-per-iteration 256 --minibatches 4 --epochs "
    "2 --quiet";
// Slow enough (about 0.1 s an iteration) to be interrupted part way.
const std::string kHopper =
    "--env Hopper-v4 --envs 2 --threads 2 --steps-per-iteration 512 --minibatches 8 --epochs 4 "
    "--quiet --seed 4";
// Its iterations: the interruption comes after the fifth. Under the
// sanitizers an iteration takes about 5 times as long, so half as many
// leave the same margin in time.
#ifdef POSA_TESTS_SANITIZED
constexpr int kHopperIterations = 30;
#else
constexpr int kHopperIterations = 60;
#endif
const std::string kHopperSteps = " --steps " + std::to_string(512 * kHopperIterations);

TEST(CliTrain, AsdgLogsItsCriticAndQuotesThePartition) {
  const fs::path d = fresh_dir("asdg");
  const auto r = run_cli(
      "train --env Quadratic-m6-k2 --envs 2 --threads 2 --steps-per-iteration 256 --minibatches 4 "
      "--epochs 2 --quiet --estimator asdg --subspaces 2 --partition-warmup 0 "
      "--partition-patience 1 --steps 768 --out " +
      d.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto rows = read_lines(d / "progress.csv");
  ASSERT_EQ(rows.size(), 4u);
  const auto& last = rows.back();
  // A two-block partition of six dims holds commas, so its field is quoted
  // and every row still has exactly as many fields as the header.
  const auto q = last.find('"');
  ASSERT_NE(q, std::string::npos) << last;
  EXPECT_EQ(last.back(), '"') << last;
  EXPECT_NE(last.find('|', q), std::string::npos) << last;
  // Before the quoted field: the header's columns but the last, each ending in a comma.
  const auto header_fields = std::count(rows[0].begin(), rows[0].end(), ',');
  EXPECT_EQ(std::count(last.begin(), last.begin() + static_cast<long>(q), ','), header_fields)
      << last;
  // critic_loss (the ninth column) is filled in for a preset with a critic.
  std::vector<std::string> fields;
  std::stringstream ss(last.substr(0, q));
  for (std::string f; std::getline(ss, f, ',');) fields.push_back(f);
  ASSERT_GT(fields.size(), 8u);
  EXPECT_FALSE(fields[8].empty()) << last;
  EXPECT_GT(std::stod(fields[8]), 0.0) << last;
  std::ifstream cfg_in(d / "config.json");
  const auto cfg = nlohmann::json::parse(cfg_in);
  EXPECT_EQ(cfg["estimator"], "asdg");
  EXPECT_EQ(cfg["baseline"], "rb");
  EXPECT_EQ(cfg["covariance"], "block");
  EXPECT_EQ(cfg["subspaces"], "2");
}

TEST(CliVariance, PrintsTheTableAsJson) {
  const auto r = run_cli("variance --env Quadratic-m6-k2 --repeats 50 --batch 8 --json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto j = nlohmann::json::parse(r.output);
  EXPECT_EQ(j["env"], "Quadratic-m6-k2");
  EXPECT_EQ(j["critic"], "oracle");
  ASSERT_EQ(j["estimators"].size(), 4u);
  for (const auto& e : j["estimators"]) {
    for (const char* key : {"name", "bias_rel", "bias_se", "var_rel", "var_ratio_to_ppo"})
      EXPECT_TRUE(e.contains(key)) << key;
  }
  EXPECT_EQ(j["estimators"][0]["name"], "ppo");
  EXPECT_DOUBLE_EQ(j["estimators"][0]["var_ratio_to_ppo"].get<double>(), 1.0);
  const auto bad = run_cli("variance --env Hopper-v4");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.output.find("Quadratic"), std::string::npos) << bad.output;
}

TEST(CliTrain, WritesTheRunDirectoryAndResumesToTheSameRows) {
  const fs::path a = fresh_dir("a"), b = fresh_dir("b");
  auto r = run_cli("train " + kSmall + " --steps 1536 --seed 4 --out " + a.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(fs::exists(a / "checkpoint.posa"));
  const auto rows = read_lines(a / "progress.csv");
  ASSERT_EQ(rows.size(), 7u);  // header + 6 iterations
  for (const char* col :
       {"iteration", "total_steps", "wall_s", "sps", "episode_return_mean", "episodes",
        "policy_loss", "value_loss", "critic_loss", "approx_kl", "clip_frac", "entropy",
        "critic_epochs", "baseline_scale", "subspaces", "partition"})
    EXPECT_NE(rows[0].find(col), std::string::npos) << col;
  std::ifstream cfg_in(a / "config.json");
  const auto cfg = nlohmann::json::parse(cfg_in);
  EXPECT_EQ(cfg["env"], "Quadratic-m4-k2");
  EXPECT_EQ(cfg["seed"], 4);
  EXPECT_EQ(cfg["steps_per_iteration"], 256);
  EXPECT_TRUE(cfg.contains("version"));

  // Three iterations, then --resume to six: rows 4-6 must equal the
  // uninterrupted run's except for the timing columns.
  r = run_cli("train " + kSmall + " --steps 768 --seed 4 --out " + b.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // Resuming a finished run does nothing and keeps its rows.
  r = run_cli("train --resume " + b.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(read_lines(b / "progress.csv").size(), 4u);  // nothing left to do: rows unchanged

  // A run stopped by Ctrl-C resumes to the same rows as the uninterrupted one.
  const fs::path full = fresh_dir("full"), c = fresh_dir("c");
  r = run_cli("train " + kHopper + kHopperSteps + " --out " + full.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto hopper_rows = read_lines(full / "progress.csv");
  ASSERT_EQ(hopper_rows.size(), static_cast<size_t>(kHopperIterations + 1));
  // Interrupted after its fifth iteration's row, however slow the machine.
  r = testing::run_cli_interrupted("train " + kHopper + kHopperSteps + " --out " + c.string(),
                                   {(c / "progress.csv").string()}, 6);
  ASSERT_EQ(r.exit_code, 130) << "the run was not interrupted (it may have finished first)\n"
                              << r.output;
  EXPECT_NE(r.output.find("interrupted: saved iteration"), std::string::npos) << r.output;
  r = run_cli("train --resume " + c.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto resumed = read_lines(c / "progress.csv");
  ASSERT_EQ(resumed.size(), hopper_rows.size());
  auto strip_timing = [](const std::string& line) {
    std::stringstream in(line);
    std::string cell, out;
    for (int i = 0; std::getline(in, cell, ','); ++i)
      if (i != 2 && i != 3) out += cell + ",";
    return out;
  };
  for (size_t i = 1; i < hopper_rows.size(); ++i)
    EXPECT_EQ(strip_timing(resumed[i]), strip_timing(hopper_rows[i])) << "row " << i;

  r = run_cli("eval --run " + a.string() + " --episodes 3 --json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto ev = nlohmann::json::parse(r.output);
  EXPECT_EQ(ev["episodes"], 3);
  EXPECT_EQ(ev["returns"].size(), 3u);
  EXPECT_LE(ev["min"].get<double>(), ev["mean"].get<double>());
  EXPECT_LE(ev["mean"].get<double>(), ev["max"].get<double>());
  for (const auto& d : {a, b, c, full}) fs::remove_all(d);
}

TEST(CliTrain, ConfigFileKeysSetOptions) {
  const fs::path d = fresh_dir("cfg");
  fs::create_directories(d);
  std::ofstream(d / "run.toml") << "gamma = 0.9\nlearning_rate = 0.001\nepochs = 3\n";
  auto r = run_cli("train " + kSmall + " --steps 256 --config " + (d / "run.toml").string() +
                   " --out " + (d / "run").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream in(d / "run" / "config.json");
  const auto cfg = nlohmann::json::parse(in);
  EXPECT_DOUBLE_EQ(cfg["gamma"].get<double>(), 0.9);
  EXPECT_DOUBLE_EQ(cfg["learning_rate"].get<double>(), 0.001);
  EXPECT_EQ(cfg["epochs"], 2);  // the command line's --epochs 2 overrides the file
  fs::remove_all(d);
}

TEST(CliTrain, BadInputIsAOneLineError) {
  const fs::path d = fresh_dir("bad");
  struct Case {
    std::string args, needle;
  };
  for (const Case& cs :
       {Case{"train --env Nope-v0 --out " + d.string(), "unknown environment 'Nope-v0'"},
        Case{"train --envs 0", "envs must lie in [1, 4096], got 0"},
        Case{"train --estimator reinforce", "estimator: 'reinforce' is not one of"},
        Case{"train --env Hopper-v4 --minibatches 5000 --out " + d.string(), "minibatches (5000)"},
        Case{"train --learning-rate x", "learning_rate: 'x' is not a number"},
        Case{"train --steps 99999999999999999999", "steps: '99999999999999999999' is out of range"},
        Case{"train --gamma 2", "gamma must lie in [0, 1], got 2"},
        Case{"train --resume " + d.string() + "-missing", "no checkpoint.posa"},
        Case{"eval --run " + d.string() + "-missing", "no checkpoint.posa"},
        Case{"train --bogus", "bogus"}}) {
    const auto r = run_cli(cs.args);
    EXPECT_NE(r.exit_code, 0) << cs.args;
    EXPECT_NE(r.output.find(cs.needle), std::string::npos) << cs.args << "\n" << r.output;
    EXPECT_LE(std::count(r.output.begin(), r.output.end(), '\n'), 2) << cs.args << "\n" << r.output;
  }
  // A run directory is never overwritten by accident.
  ASSERT_EQ(run_cli("train " + kSmall + " --steps 256 --out " + d.string()).exit_code, 0);
  const auto again = run_cli("train " + kSmall + " --steps 256 --out " + d.string());
  EXPECT_NE(again.exit_code, 0);
  EXPECT_NE(again.output.find("already holds a run"), std::string::npos) << again.output;
  fs::remove_all(d);
}

// One id's entry, for any member of a family or a composite.
TEST(CliEnvs, DescribesAnyOneId) {
  const auto q = run_cli("envs --env Quadratic-m30-k5 --json");
  ASSERT_EQ(q.exit_code, 0) << q.output;
  const auto e = nlohmann::json::parse(q.output);
  EXPECT_EQ(e["id"], "Quadratic-m30-k5");
  EXPECT_EQ(e["act_dim"], 30);
  EXPECT_EQ(e["true_partition"].size(), 5u);
  EXPECT_FALSE(e["options"].get<std::string>().empty());
  const auto c = nlohmann::json::parse(run_cli("envs --env 3x-Ant-v4 --json").output);
  EXPECT_EQ(c["act_dim"], 24);
  EXPECT_EQ(c["true_partition"].size(), 3u);
  const auto z =
      nlohmann::json::parse(run_cli("envs --env Quadratic-m6-k2:horizon=9 --json").output);
  EXPECT_EQ(z["horizon"], 9);
  const auto bad = run_cli("envs --env Nope-v0");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.output.find("unknown environment 'Nope-v0'"), std::string::npos) << bad.output;
}

TEST(CliEnvs, JsonListsEveryTaskWithItsSizes) {
  const auto r = run_cli("envs --json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto envs = nlohmann::json::parse(r.output);
  std::map<std::string, nlohmann::json> by_id;
  for (const auto& e : envs) by_id[e["id"]] = e;
  for (const char* id :
       {"Hopper-v4", "Walker2d-v4", "HalfCheetah-v4", "Ant-v4", "Humanoid-v4", "2x-Hopper-v4",
        "3x-Hopper-v4", "2x-Walker2d-v4", "2x-Ant-v4", "Quadratic-m4-k2", "Quadratic-m10-k2",
        "Quadratic-m20-k4", "Quadratic-m40-k8", "PointMass-n20"})
    ASSERT_TRUE(by_id.count(id)) << id;
  EXPECT_EQ(by_id["Hopper-v4"]["obs_dim"], 11);
  EXPECT_EQ(by_id["Humanoid-v4"]["act_dim"], 17);
  EXPECT_EQ(by_id["Ant-v4"]["horizon"], 1000);
  const std::string xml = by_id["Hopper-v4"]["model_xml"];
  EXPECT_TRUE(fs::path(xml).is_absolute());
  EXPECT_TRUE(fs::exists(xml));
  EXPECT_FALSE(by_id["Hopper-v4"].contains("true_partition"));
  EXPECT_EQ(by_id["3x-Hopper-v4"]["true_partition"].size(), 3u);
  EXPECT_EQ(by_id["Quadratic-m40-k8"]["true_partition"].size(), 8u);
  EXPECT_EQ(by_id["Quadratic-m4-k2"]["horizon"], 200);
  EXPECT_EQ(by_id["PointMass-n20"]["obs_dim"], 100);
  EXPECT_EQ(by_id["PointMass-n20"]["act_dim"], 40);
  EXPECT_EQ(by_id["PointMass-n20"]["true_partition"].size(), 20u);
}

TEST(CliBench, JsonHasTheDocumentedKeys) {
  const auto r =
      run_cli("bench --json --env Hopper-v4 --seconds 0.05 --envs 2 --train-iterations 1");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto j = nlohmann::json::parse(r.output);
  ASSERT_EQ(j["tasks"].size(), 1u);
  const auto& t = j["tasks"][0];
  EXPECT_EQ(t["env"], "Hopper-v4");
  for (const char* key : {"raw_sps_2t", "vecenv_sps_1t", "vecenv_sps_2t"})
    EXPECT_GT(t[key].get<double>(), 0.0) << key;
  EXPECT_GT(t["train_sps"]["ppo"].get<double>(), 0.0);
  EXPECT_NE(run_cli("bench --env Nope-v0").exit_code, 0);
}

TEST(CliBench, LargeAddsTheTasksOfAThousandActionDims) {
  const auto r = run_cli(
      "bench --json --large --env Quadratic-m4-k2 --seconds 0.05 --envs 2 --train-iterations 0");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto j = nlohmann::json::parse(r.output);
  std::vector<std::string> ids;
  for (const auto& t : j["tasks"]) ids.push_back(t["env"]);
  EXPECT_EQ(
      ids, (std::vector<std::string>{"Quadratic-m4-k2", "PointMass-n500", "Quadratic-m1000-k200"}));
}

// Every settings file of configs/ is read and accepted by train (the
// command line's flags override the file: a tiny run of its settings).
const fs::path kConfigs = fs::path(POSA_TEST_DATA_DIR) / ".." / ".." / "configs";
const std::string kTiny =
    " --steps 256 --envs 2 --steps-per-iteration 128 --policy-hidden 8,8 --value-hidden 8,8 "
    "--quiet --out ";

nlohmann::json read_config(const fs::path& run) {
  std::ifstream in(run / "config.json");
  return nlohmann::json::parse(in);
}

TEST(CliTrain, EveryShippedConfigIsAccepted) {
  int files = 0;
  for (const auto& entry : fs::recursive_directory_iterator(kConfigs)) {
    if (entry.path().extension() != ".toml") continue;
    ++files;
    const fs::path d = fresh_dir("config-" + entry.path().stem().string());
    const auto r =
        run_cli("train --env Ant-v4 --config " + entry.path().string() + kTiny + d.string());
    EXPECT_EQ(r.exit_code, 0) << entry.path() << ": " << r.output;
  }
  EXPECT_GE(files, 2);
}

// --tuned is the task's file in configs/tuned, compiled in: the same run
// settings as --config with that file, and the command line overrides it.
TEST(CliTrain, TunedSettingsAreTheTasksFileInConfigs) {
  int tasks = 0;
  for (const auto& entry : fs::directory_iterator(kConfigs / "tuned")) {
    const std::string task = entry.path().stem().string();
    ++tasks;
    const fs::path tuned = fresh_dir("tuned-" + task), file = fresh_dir("tuned-file-" + task);
    auto r = run_cli("train --env " + task + " --tuned" + kTiny + tuned.string());
    ASSERT_EQ(r.exit_code, 0) << r.output;
    r = run_cli("train --env " + task + " --config " + entry.path().string() + kTiny +
                file.string());
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_EQ(read_config(tuned), read_config(file)) << task;
    EXPECT_NE(read_config(tuned),
              [&] {
                const fs::path plain = fresh_dir("tuned-none-" + task);
                EXPECT_EQ(run_cli("train --env " + task + kTiny + plain.string()).exit_code, 0);
                return read_config(plain);
              }())
        << task << ": its tuned file changes nothing";
    const fs::path over = fresh_dir("tuned-over-" + task);
    r = run_cli("train --env " + task + " --tuned --init-log-std -0.25" + kTiny + over.string());
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_EQ(read_config(over)["init_log_std"].get<double>(), -0.25);
  }
  EXPECT_GE(tasks, 1);
}

TEST(CliTrain, TunedNamesWhatIsMissing) {
  auto r = run_cli("train --env Quadratic-m4-k2 --tuned" + kTiny + fresh_dir("tuned-q").string());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--tuned: no tuned settings for Quadratic-m4-k2 (tuned: "),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("Ant-v4"), std::string::npos) << r.output;
  r = run_cli("train --resume " + fresh_dir("tuned-r").string() + " --tuned");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--tuned applies to a new run"), std::string::npos) << r.output;
  r = run_cli("eval --tuned");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("--tuned is an option of posa train"), std::string::npos) << r.output;
}

// The end-to-end runs with a settings file's settings on one thread: the
// ratio is then against one thread's raw rate; a bad key names its line.
TEST(CliBench, TrainingRunsTakeASettingsFileAndAThreadCount) {
  const fs::path d = fresh_dir("bench-config");
  fs::create_directories(d);
  std::ofstream(d / "small.toml") << "steps_per_iteration = 512\nepochs = 2\n";
  const auto r = run_cli(
      "bench --json --env Hopper-v4 --seconds 0.05 --envs 2 "
      "--train-iterations 1 --train-threads 1 --train-config " +
      (d / "small.toml").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto t = nlohmann::json::parse(r.output)["tasks"][0];
  EXPECT_GT(t["train_ppo_over_raw_1t"].get<double>(), 0.0);
  EXPECT_FALSE(t.contains("train_ppo_over_raw_2t"));

  std::ofstream(d / "bad.toml") << "epochs = 2\nno_such_setting = 1\n";
  const auto bad = run_cli("bench --env Hopper-v4 --train-config " + (d / "bad.toml").string());
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.output.find("bad.toml:2"), std::string::npos) << bad.output;
}

// The FLOP counts against a hand count: Quadratic-m4-k2 observes its 4
// state values and acts in 4 dims; two hidden layers of 8. Per layer
// n_in x n_out multiply-adds: 32, 64, 32 (policy) and 32, 64, 8 (value);
// forward 2 x, weight gradients 2 x, hidden-input gradients 2 x all but
// the first layer.
TEST(CliBench, UpdateGridReportsFlopRatesBesideAPeak) {
  const auto r = run_cli(
      "bench --update --json --env Quadratic-m4-k2 --widths 8 --minibatches 2048 --threads 1");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto j = nlohmann::json::parse(r.output);
  EXPECT_EQ(j["env"], "Quadratic-m4-k2");
  EXPECT_GT(j["gemm_peak_gflops"]["1"].get<double>(), 0.0);
  ASSERT_EQ(j["update"].size(), 1u);
  const auto& row = j["update"][0];
  EXPECT_EQ(row["width"], 8);
  EXPECT_EQ(row["minibatch"], 2048);
  EXPECT_EQ(row["threads"], 1);
  EXPECT_DOUBLE_EQ(row["flops_per_sample"]["policy"].get<double>(),
                   4.0 * (32 + 64 + 32) + 2.0 * (64 + 32));
  EXPECT_DOUBLE_EQ(row["flops_per_sample"]["value"].get<double>(),
                   4.0 * (32 + 64 + 8) + 2.0 * (64 + 8));
  for (const char* key : {"update_ms_per_epoch", "update_gflops", "update_share_of_peak",
                          "policy_gflops_per_thread", "value_gflops_per_thread"})
    EXPECT_GT(row[key].get<double>(), 0.0) << key;

  const auto bad = run_cli("bench --update --env Quadratic-m4-k2 --minibatches 100");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.output.find("minibatch 100 does not divide the 4096 steps"), std::string::npos)
      << bad.output;
}

}  // namespace
}  // namespace posa
