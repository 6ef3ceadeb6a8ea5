// Environment plugins (posa/env/plugin.hpp): a shared library built
// against posa's headers only registers its tasks in the loading
// program's registry; each way loading can go wrong is one line naming it.

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>

#include "error_matchers.hpp"
#include "posa/algo/task.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/env/plugin.hpp"
#include "posa/env/registry.hpp"
#include "small_spec.hpp"

namespace posa {
namespace {

std::string plugin(const std::string& name) {
  return std::string(POSA_TEST_PLUGIN_DIR) + "/libposa_test_" + name + ".so";
}

std::string load_error(const std::string& path) {
  try {
    env::load_env_plugin(path);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(Plugin, RegistersItsTasksWithTheirSource) {
  env::load_env_plugin(plugin("broken_env"));
  ASSERT_TRUE(env::is_registered("Broken-v0"));
  const env::EnvInfo info = env::describe_env("Broken-v0:fault=none");
  EXPECT_EQ(info.source, std::filesystem::canonical(plugin("broken_env")).string());
  EXPECT_NE(info.options.find("fault="), std::string::npos);
  const auto e = env::make_env("Broken-v0");
  EXPECT_EQ(e->act_dim(), 2);
  EXPECT_EQ(env::describe_env("Hopper-v4").source, "posa");
}

TEST(Plugin, LoadsOncePerFile) {
  env::load_env_plugin(plugin("broken_env"));
  env::load_env_plugin(plugin("broken_env"));  // no "registered twice"
  const auto loaded = env::loaded_env_plugins();
  EXPECT_EQ(std::count(loaded.begin(), loaded.end(),
                       std::filesystem::canonical(plugin("broken_env")).string()),
            1);
}

TEST(Plugin, ErrorsNameTheFileAndTheFault) {
  EXPECT_EQ(load_error("/nonexistent/libmissing.so"),
            "env plugin '/nonexistent/libmissing.so': no such file");
  const std::string no_entry = load_error(plugin("no_entry"));
  EXPECT_NE(no_entry.find("has no function posa_env_plugin"), std::string::npos) << no_entry;
  const std::string abi = load_error(plugin("wrong_abi"));
  // Built in two steps: GCC 12 warns falsely (-Warray-bounds) on the
  // literal + to_string concatenation once inlined.
  std::string wrong_abi = "was built for plugin ABI ";
  wrong_abi += std::to_string(env::kEnvPluginAbi + 1);
  EXPECT_NE(abi.find(wrong_abi), std::string::npos) << abi;
  EXPECT_NE(abi.find("rebuild it"), std::string::npos) << abi;
  const std::string twice = load_error(plugin("duplicate_id"));
  EXPECT_NE(twice.find("'Hopper-v4' is already registered"), std::string::npos) << twice;
  EXPECT_EQ(twice.find('\n'), std::string::npos);
  // Not a shared library at all.
  const auto text = std::filesystem::temp_directory_path() / "posa-not-a-plugin.so";
  std::ofstream(text) << "not an ELF file\n";
  const std::string bad = load_error(text.string());
  EXPECT_NE(bad.find("cannot be loaded"), std::string::npos) << bad;
  std::filesystem::remove(text);
}

TEST(Plugin, ARunRecordsItsPluginsAndItsTaskIsMadeFromThem) {
  algo::RunSpec spec = testing::small_spec("Broken-v0", "ppo", 2, 128);
  spec.env_plugin = {plugin("broken_env")};
  algo::Trainer trainer(spec);
  ASSERT_EQ(trainer.spec().env_plugin.size(), 1U);
  EXPECT_TRUE(std::filesystem::path(trainer.spec().env_plugin[0]).is_absolute());
  trainer.iterate();
  EXPECT_EQ(algo::make_task(trainer.spec())->id(), "Broken-v0");
}

}  // namespace
}  // namespace posa

namespace posa {
namespace {

// A task option naming a file relative to the working directory is
// recorded absolute, so that eval and resume find it from anywhere.
TEST(TaskOptions, FileOptionsAreRecordedAbsolute) {
  const auto previous = std::filesystem::current_path();
  std::filesystem::current_path(POSA_TEST_DATA_DIR);
  algo::RunSpec spec = testing::small_spec("Hopper-v4", "ppo", 1, 128);
  spec.env_arg = {"xml_file=hopper_long_thigh.xml", "frame_skip=4"};
  algo::Trainer trainer(spec);
  std::filesystem::current_path(previous);
  EXPECT_EQ(trainer.spec().env_arg,
            (std::vector<std::string>{
                "xml_file=" + (std::filesystem::path(POSA_TEST_DATA_DIR) / "hopper_long_thigh.xml")
                                  .lexically_normal()
                                  .string(),
                "frame_skip=4"}));
  EXPECT_EQ(algo::make_task(trainer.spec())->model_xml(),
            trainer.spec().env_arg[0].substr(std::string("xml_file=").size()));
  // Names that are not files, and absolute paths, stay as given.
  EXPECT_EQ(
      algo::absolute_file_options({"xml_file=/abs/model.xml", "target_file=missing.txt", "seed=3"}),
      (std::vector<std::string>{"xml_file=/abs/model.xml", "target_file=missing.txt", "seed=3"}));
}

}  // namespace
}  // namespace posa
