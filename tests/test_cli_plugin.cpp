// posa check-env and --env-plugin through the command line: a run trained
// on a plugin's task records the plugin, and eval and --resume load it
// again from any working directory.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "cli_runner.hpp"

namespace posa {
namespace {

namespace fs = std::filesystem;
using testing::fresh_dir;
using testing::run_cli;
using testing::run_shell;

const std::string kPluginFile = "libposa_test_broken_env.so";
const std::string kPlugin = std::string(POSA_TEST_PLUGIN_DIR) + "/" + kPluginFile;

TEST(CliCheckEnv, PassesABuiltinTask) {
  const auto r = run_cli("check-env Quadratic-m6-k2");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("check-env Quadratic-m6-k2"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("pass  sizes and bounds"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("pass  true partition"), std::string::npos) << r.output;
}

TEST(CliCheckEnv, NamesEveryFailureOfAPluginsTask) {
  auto r = run_cli("check-env Broken-v0:fault=state --env-plugin " + kPlugin);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("FAIL  state save and load"), std::string::npos) << r.output;
  EXPECT_NE(
      r.output.find("posa: error: Broken-v0:fault=state fails 1 check(s): state save and load"),
      std::string::npos)
      << r.output;
  r = run_cli("check-env Broken-v0 --env-arg fault=partition --env-plugin " + kPlugin + " --json");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  const auto json = nlohmann::json::parse(r.output.substr(0, r.output.rfind("posa: error")));
  EXPECT_FALSE(json["passed"].get<bool>());
  EXPECT_EQ(json["checks"].back()["verdict"], "FAIL");
}

TEST(CliCheckEnv, WithoutThePluginTheIdIsUnknown) {
  const auto r = run_cli("check-env Broken-v0");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find("unknown environment 'Broken-v0'"), std::string::npos) << r.output;
}

TEST(CliPlugin, ListsAPluginsTaskWithItsSource) {
  const auto r = run_cli("envs --env-plugin " + kPlugin + " --env Broken-v0 --json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto row = nlohmann::json::parse(r.output);
  EXPECT_EQ(row["act_dim"], 2);
  EXPECT_EQ(row["source"], fs::canonical(kPlugin).string());
  EXPECT_EQ(run_cli("envs --env-plugin /nonexistent.so").output,
            "posa: error: env plugin '/nonexistent.so': no such file\n");
}

TEST(CliPlugin, ARunReloadsItsPluginForEvalAndResume) {
  const fs::path run = fresh_dir("plugin-run");
  // A relative plugin path, from the plugin's directory.
  auto r = run_shell("cd '" + std::string(POSA_TEST_PLUGIN_DIR) + "' && '" + POSA_CLI_PATH +
                     "' train --env Broken-v0 --env-plugin " + kPluginFile +
                     " --envs 2 --steps-per-iteration 128 --minibatches 4 --epochs 2 --steps 256 "
                     "--quiet --out " +
                     run.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto cfg = nlohmann::json::parse(std::ifstream(run / "config.json"));
  ASSERT_EQ(cfg["env_plugin"].size(), 1U);
  EXPECT_EQ(cfg["env_plugin"][0], fs::path(kPlugin).lexically_normal().string());
  r = run_shell("cd / && '" + std::string(POSA_CLI_PATH) + "' eval --run " + run.string() +
                " --episodes 2 --json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run_shell("cd / && '" + std::string(POSA_CLI_PATH) + "' train --resume " + run.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  fs::remove_all(run);
}

// posa compare passes the plugin to every run, and a second compare
// reuses the finished runs: their recorded (absolute) plugin path agrees
// with the relative one given again.
TEST(CliPlugin, CompareRunsAndReusesRunsOfAPluginsTask) {
  const fs::path out = fresh_dir("plugin-compare");
  const std::string compare = "cd '" + std::string(POSA_TEST_PLUGIN_DIR) + "' && '" +
                              POSA_CLI_PATH + "' compare --env Broken-v0 --env-plugin " +
                              kPluginFile + " --estimators ppo --seeds 1 --steps 2048 --out " +
                              out.string();
  auto r = run_shell(compare);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(fs::exists(out / "summary.json"));
  r = run_shell(compare);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  fs::remove_all(out);
}

}  // namespace
}  // namespace posa
