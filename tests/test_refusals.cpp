// Inputs that were once taken without a word or refused with a misleading
// message, each now honoured or refused in one line that names the
// problem: config files (a directory, a fractional integer, a key twice),
// a checkpoint that is a directory or another run's, a plugin that is a
// directory or a device, nested composites past the copy bound, too many
// environments, non-finite observations and rewards, bare boolean flags,
// an evaluation cut off at a run's last iteration, and a first iteration
// long enough to need a word.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>

#include "cli_runner.hpp"
#include "error_matchers.hpp"
#include "posa/algo/saved_policy.hpp"
#include "posa/algo/spec.hpp"
#include "posa/env/registry.hpp"
#include "posa/env/vec_env.hpp"
#include "posa/io/checkpoint.hpp"

namespace posa {
namespace {

namespace fs = std::filesystem;
using testing::fresh_dir;
using testing::run_cli;

const std::string kSmall =
    "--env Quadratic-m4-k2 --envs 2 --threads 1 --steps-per-iteration 256 --minibatches 4 "
    "--epochs 2 --quiet";

nlohmann::json read_json(const fs::path& p) {
  std::ifstream in(p);
  return nlohmann::json::parse(in);
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p);
  return {std::istreambuf_iterator<char>(in), {}};
}

// A refusal: non-zero exit, `needle` in the output, at most one line of
// posa's own (CLI11 adds "Run with --help" to its parse errors).
void expect_refused(const testing::CliResult& r, const std::string& needle,
                    const std::string& what) {
  EXPECT_NE(r.exit_code, 0) << what << "\n" << r.output;
  EXPECT_NE(r.output.find(needle), std::string::npos) << what << "\n" << r.output;
  EXPECT_LE(std::count(r.output.begin(), r.output.end(), '\n'), 2) << what << "\n" << r.output;
}

TEST(Refusals, ConfigThatIsADirectoryIsRefused) {
  const fs::path d = fresh_dir("config-dir");
  fs::create_directories(d / "settings");
  expect_refused(run_cli("train " + kSmall + " --steps 256 --config " + (d / "settings").string() +
                         " --out " + (d / "run").string()),
                 "is a directory, not a settings file", "--config DIR");
  EXPECT_FALSE(fs::exists(d / "run"));
  fs::remove_all(d);
}

TEST(Refusals, ConfigFileValuesAreCheckedAsTheCommandLineChecksThem) {
  const fs::path d = fresh_dir("config-values");
  fs::create_directories(d);
  std::ofstream(d / "fraction.toml") << "steps = 2048.5\n";
  expect_refused(run_cli("train " + kSmall + " --config " + (d / "fraction.toml").string() +
                         " --out " + (d / "a").string()),
                 "steps: '2048.5' is not an integer", "a fractional integer");
  std::ofstream(d / "twice.toml")
      << "steps = 2048\n# again, with dashes\nsteps-per-iteration = 256\n"
      << "steps_per_iteration = 512\n";
  expect_refused(run_cli("train " + kSmall + " --config " + (d / "twice.toml").string() +
                         " --out " + (d / "b").string()),
                 "twice.toml:4: 'steps_per_iteration' is set a second time (first at " +
                     (d / "twice.toml").string() + ":3)",
                 "a key twice");
  EXPECT_FALSE(fs::exists(d / "a"));
  EXPECT_FALSE(fs::exists(d / "b"));
  fs::remove_all(d);
}

TEST(Refusals, BareBooleanSettingsMeanTrue) {
  const fs::path d = fresh_dir("bare-bool");
  // Bare, before another option and last; with a value, either way.
  struct Case {
    std::string args;
    bool tensorboard;
  };
  int k = 0;
  for (const Case& c :
       {Case{"--tensorboard --steps 256", true}, Case{"--steps 256 --tensorboard", true},
        Case{"--tensorboard false --steps 256", false},
        Case{"--tensorboard=false --steps 256", false},
        Case{"--tensorboard true --steps 256", true}}) {
    const fs::path run = d / std::to_string(k++);
    const auto r = run_cli("train " + kSmall + " " + c.args + " --out " + run.string());
    ASSERT_EQ(r.exit_code, 0) << c.args << "\n" << r.output;
    EXPECT_EQ(read_json(run / "config.json")["tensorboard"].get<bool>(), c.tensorboard) << c.args;
  }
  expect_refused(run_cli("train " + kSmall + " --tensorboard maybe --out " + (d / "x").string()),
                 "tensorboard: 'maybe' is not true or false", "a word that is not a boolean");
  fs::remove_all(d);
}

TEST(Refusals, CheckpointThatIsADirectoryIsNamed) {
  const fs::path d = fresh_dir("ck-dir");
  ASSERT_EQ(run_cli("train " + kSmall + " --steps 256 --out " + d.string()).exit_code, 0);
  fs::remove(d / "checkpoint.posa");
  fs::create_directories(d / "checkpoint.posa");
  for (const std::string& cmd :
       {"eval --run " + d.string(), "export --run " + d.string() + " --out " + (d / "p.h").string(),
        "train --resume " + d.string()})
    expect_refused(run_cli(cmd), (d / "checkpoint.posa").string() + " is a directory, not a file",
                   cmd);
  testing::expect_error([&] { (void)io::Checkpoint::read(d / "checkpoint.posa"); },
                        {"is a directory, not a file"});
  fs::remove_all(d);
}

TEST(Refusals, CheckpointOfAnotherRunIsRefusedByEvalAndExport) {
  const fs::path d = fresh_dir("ck-other");
  const fs::path quadratic = d / "quadratic", hopper = d / "hopper";
  ASSERT_EQ(run_cli("train " + kSmall + " --steps 256 --out " + quadratic.string()).exit_code, 0);
  ASSERT_EQ(run_cli("train --env Hopper-v4 --envs 1 --threads 1 --steps-per-iteration 256 "
                    "--minibatches 4 --epochs 1 --quiet --steps 256 --out " +
                    hopper.string())
                .exit_code,
            0);
  // Its own checkpoint is read.
  EXPECT_NO_THROW((void)algo::read_policy(quadratic));
  fs::copy_file(hopper / "checkpoint.posa", quadratic / "checkpoint.posa",
                fs::copy_options::overwrite_existing);
  const std::string needle = "checkpoint.posa is not the run of " +
                             (quadratic / "config.json").string() +
                             ": its env is 'Hopper-v4' where config.json has 'Quadratic-m4-k2'";
  expect_refused(run_cli("eval --run " + quadratic.string()), needle, "eval");
  expect_refused(run_cli("export --run " + quadratic.string() + " --out " + (d / "p.h").string()),
                 needle, "export");
  EXPECT_FALSE(fs::exists(d / "p.h"));
  testing::expect_error([&] { (void)algo::read_policy(quadratic); }, {needle});
  fs::remove_all(d);
}

TEST(Refusals, PluginThatIsNotALibraryFileIsNamed) {
  const fs::path d = fresh_dir("plugin-dir");
  fs::create_directories(d);
  expect_refused(run_cli("envs --env-plugin " + d.string()),
                 "env plugin '" + d.string() + "' is a directory, not a shared library",
                 "a directory");
  expect_refused(run_cli("envs --env-plugin /dev/null"),
                 "env plugin '/dev/null' is not a regular file", "a device");
  expect_refused(run_cli("envs --env-plugin " + (d / "none.so").string()), "no such file",
                 "a missing file");
  fs::remove_all(d);
}

TEST(Refusals, NestedCompositesAreBoundedByTheirCopiesInAll) {
  testing::expect_error([] { (void)env::make_env("64x-64x-Hopper-v4"); },
                        {"composite '64x-64x-Hopper-v4' holds 4096 copies of its task "
                         "in all; nested composites multiply, and at most 64"});
  testing::expect_error([] { (void)env::make_env("2x-4x-9x-Quadratic-m4-k2"); },
                        {"holds 72 copies"});
  // Within the bound, nested composites are made, with every copy's dims.
  const auto nested = env::make_env("8x-8x-Quadratic-m4-k2");
  EXPECT_EQ(nested->act_dim(), 256);
  EXPECT_EQ(env::make_env("64x-Quadratic-m4-k2")->act_dim(), 256);
  const auto r = run_cli("train --env 64x-64x-Hopper-v4 --steps 256 --quiet");
  expect_refused(r, "holds 4096 copies", "posa train");
}

TEST(Refusals, VecEnvHoldsAtMostTheEnvsBound) {
  const env::EnvFactory quadratic = env::env_factory("Quadratic-m4-k2", {});
  testing::expect_error([&] { env::VecEnv(quadratic, env::kMaxEnvs + 1, 1, 0); },
                        {"the number of environments must be 1..4096, got 4097"});
  // The envs setting has the same bound.
  algo::RunSpec spec;
  EXPECT_NO_THROW(algo::set_setting(spec, "envs", std::to_string(env::kMaxEnvs)));
  EXPECT_THROW(algo::set_setting(spec, "envs", std::to_string(env::kMaxEnvs + 1)), Error);
}

// A task whose observation entry 1 turns NaN at its third step, or whose
// reward is infinite there.
class TurnsNonFinite final : public env::Env {
 public:
  explicit TurnsNonFinite(bool reward) : reward_(reward) {}
  [[nodiscard]] std::string id() const override { return "TurnsNonFinite"; }
  [[nodiscard]] Index obs_dim() const override { return 2; }
  [[nodiscard]] Index act_dim() const override { return 1; }
  [[nodiscard]] const VectorD& action_low() const override { return low_; }
  [[nodiscard]] const VectorD& action_high() const override { return high_; }
  [[nodiscard]] int horizon() const override { return 100; }
  void reset(std::uint64_t, std::span<double> obs) override {
    t_ = 0;
    std::fill(obs.begin(), obs.end(), 0.0);
  }
  env::StepResult step(std::span<const double>, std::span<double> obs) override {
    ++t_;
    const bool bad = t_ == 3;
    obs[0] = 0.0;
    obs[1] = bad && !reward_ ? std::nan("") : 0.0;
    return {bad && reward_ ? std::numeric_limits<double>::infinity() : 0.0, false, false};
  }
  [[nodiscard]] int elapsed_steps() const override { return t_; }
  void save_state(io::ByteWriter&) const override {}
  void load_state(io::ByteReader&) override {}

 private:
  bool reward_;
  int t_ = 0;
  VectorD low_ = VectorD::Constant(1, -1.0), high_ = VectorD::Constant(1, 1.0);
};

TEST(Refusals, NonFiniteObservationsAndRewardsNameTheEnvironmentAndTheEntry) {
  for (const bool reward : {false, true}) {
    env::VecEnv v([reward] { return std::make_unique<TurnsNonFinite>(reward); }, 2, 1, 0);
    v.reset();
    const Matrix zero = Matrix::Zero(1, 2);
    v.step(zero);
    v.step(zero);
    if (reward) {
      testing::expect_error([&] { v.step(zero); },
                            {"TurnsNonFinite (environment 0) returned a non-finite reward (inf)"});
    } else {
      testing::expect_error([&] { v.step(zero); },
                            {"TurnsNonFinite (environment 0) returned a non-finite "
                             "observation[1] (nan) from step()"});
    }
  }
}

TEST(Refusals, EvaluationCutOffAtARunsLastIterationIsDoneAgain) {
  // 39 iterations with an evaluation every 5: the last, at 39, is the
  // run's end, not a multiple.
  const fs::path d = fresh_dir("eval-last");
  const std::string run = "train " + kSmall +
                          " --seed 7 --eval-every 5 --eval-episodes 2 --steps 9984 --out " +
                          d.string();
  ASSERT_EQ(run_cli(run).exit_code, 0);
  const std::string full = read_text(d / "eval.csv");
  ASSERT_NE(full.find("\n39,9984,"), std::string::npos) << full;
  // The last row cut part way, and cut whole.
  for (const std::size_t keep : {full.size() - 20, full.rfind("39,9984,")}) {
    std::ofstream(d / "eval.csv", std::ios::trunc) << full.substr(0, keep);
    const auto r = run_cli("train --resume " + d.string() + " --quiet");
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_EQ(read_text(d / "eval.csv"), full) << "kept " << keep << " bytes";
  }
  fs::remove_all(d);
}

TEST(Refusals, ALongFirstIterationIsToldWhileItRuns) {
  const fs::path d = fresh_dir("first-notice");
  // About half a second per iteration; the notice after 0.05 s.
  const auto r = run_cli(
      "train --env Hopper-v4 --envs 1 --threads 1 --policy-hidden 512,512 --steps 2048 --out " +
          d.string(),
      "POSA_FIRST_NOTICE_SECONDS=0.05");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("posa train: the first iteration (2048 steps) is still running after "
                          "0.05 s; the progress line comes when it ends"),
            std::string::npos)
      << r.output;
  // Once, and not with --quiet.
  const auto quiet = run_cli("train " + kSmall + " --steps 256 --out " + (d / "q").string(),
                             "POSA_FIRST_NOTICE_SECONDS=0");
  EXPECT_EQ(quiet.output.find("still running"), std::string::npos) << quiet.output;
  fs::remove_all(d);
}

}  // namespace
}  // namespace posa
