// The run specification: each setting declared once, read and written the
// same way on a command line, in a config file and in config.json.

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "error_matchers.hpp"
#include "posa/algo/spec.hpp"
#include "posa/core/error.hpp"
#include "setting_values.hpp"

namespace posa::algo {
namespace {

using testing::expect_error;
using testing::two_values;

TEST(RunSpec, EverySettingHasOneNameAFlagADocAndTwoTestValues) {
  for (const Setting& s : settings()) {
    EXPECT_FALSE(s.doc.empty()) << s.name;
    EXPECT_FALSE(s.type.empty()) << s.name;
    EXPECT_EQ(find_setting(s.name), &s);
    EXPECT_EQ(find_setting(s.flag().substr(2)), &s) << s.flag();
    EXPECT_EQ(two_values().count(std::string(s.name)), 1u) << s.name << " has no test values";
  }
  EXPECT_EQ(two_values().size(), settings().size());
  EXPECT_EQ(find_setting("lr"), nullptr);
  EXPECT_EQ(find_setting("learning-rate")->name, "learning_rate");
}

// Text in, the same text out; JSON out and back in, the same value.
TEST(RunSpec, EverySettingRoundTripsThroughTextAndJson) {
  for (const Setting& s : settings()) {
    for (const std::string& value : {two_values().at(std::string(s.name)).first,
                                     two_values().at(std::string(s.name)).second}) {
      RunSpec spec;
      if (s.repeatable) spec.env_arg.clear();
      s.set(spec, value);
      const std::string text = s.text(spec);
      RunSpec again;
      if (s.repeatable) again.env_arg.clear();
      s.set(again, text);
      EXPECT_EQ(s.text(again), text) << s.name << " = " << value;
      const nlohmann::json j = spec;
      RunSpec read;
      from_json(j, read);
      EXPECT_EQ(s.text(read), text) << s.name << " = " << value << " via " << j[s.name];
    }
  }
}

TEST(RunSpec, ListsAndOptionalsReadAsWritten) {
  RunSpec spec;
  set_setting(spec, "policy_hidden", "256, 128");
  EXPECT_EQ(spec.policy_hidden, (Sizes{256, 128}));
  set_setting(spec, "env_arg", "state=zero");
  set_setting(spec, "env-arg", "horizon=50");  // each occurrence adds
  EXPECT_EQ(spec.env_arg, (Strings{"state=zero", "horizon=50"}));
  EXPECT_FALSE(spec.gamma.has_value());
  set_setting(spec, "gamma", "0.5");
  EXPECT_EQ(spec.gamma, 0.5);
  set_setting(spec, "gamma", "");  // back to the task's
  EXPECT_FALSE(spec.gamma.has_value());
  set_setting(spec, "subspaces", "true");
  EXPECT_EQ(spec.subspaces->kind, estimator::Subspaces::Kind::kTrue);
  const nlohmann::json j = RunSpec{};
  EXPECT_TRUE(j["gamma"].is_null());
  EXPECT_TRUE(j["subspaces"].is_null());
  EXPECT_EQ(j["format"], kRunSpecFormat);
}

TEST(RunSpec, BadValuesNameTheSettingNotAFlag) {
  RunSpec spec;
  expect_error([&] { set_setting(spec, "learning_rate", "fast"); },
               {"learning_rate: 'fast' is not a number"});
  expect_error([&] { set_setting(spec, "learning_rate", "0"); },
               {"learning_rate must be positive, got 0"});
  expect_error([&] { set_setting(spec, "envs", "0"); }, {"envs must lie in [1, 4096], got 0"});
  expect_error([&] { set_setting(spec, "clip", "1"); }, {"clip must lie in (0, 1)"});
  expect_error([&] { set_setting(spec, "steps", "99999999999999999999"); }, {"out of range"});
  expect_error([&] { set_setting(spec, "steps", "-5"); }, {"steps must be at least 1"});
  expect_error([&] { set_setting(spec, "estimator", "reinforce"); },
               {"estimator: 'reinforce' is not one of ppo,gadb,adfb,asdg"});
  expect_error([&] { set_setting(spec, "policy_hidden", "64,0"); },
               {"policy_hidden must be positive, got 0"});
  expect_error([&] { set_setting(spec, "anneal_lr", "maybe"); }, {"anneal_lr", "true or false"});
  expect_error([&] { set_setting(spec, "subspaces", "0"); }, {"subspaces"});
  expect_error([&] { set_setting(spec, "lr", "1"); }, {"unknown setting 'lr'"});
  spec = RunSpec{};
  spec.envs = 8;
  spec.steps_per_iteration = 4;
  expect_error([&] { spec.validate(); }, {"steps_per_iteration (4) must be at least envs (8)"});
  spec = RunSpec{};
  spec.minibatches = 5000;
  expect_error([&] { spec.validate(); }, {"minibatches (5000)", "2048"});
}

// config.json of posa before the settings table (format 1) reads into the
// same specification; unknown keys and newer formats are refused.
TEST(RunSpec, ReadsConfigurationsOfFormatOne) {
  const nlohmann::json old = {{"env", "Hopper-v4"},     {"env_args", {"horizon=100"}},
                              {"estimator", "asdg"},    {"seed", 4},
                              {"total_steps", 20480},   {"num_envs", 2},
                              {"learning_rate", 0.001}, {"gamma", 0.99},
                              {"subspaces", "auto"},    {"baseline", "rb"},
                              {"covariance", "block"},  {"ranks", 1},
                              {"activation", "tanh"},   {"version", "0.1.0"}};
  RunSpec spec;
  from_json(old, spec);
  EXPECT_EQ(spec.steps, 20480);
  EXPECT_EQ(spec.envs, 2);
  EXPECT_EQ(spec.env_arg, (Strings{"horizon=100"}));
  EXPECT_EQ(spec.estimator, estimator::Preset::kAsdg);
  EXPECT_EQ(spec.subspaces->kind, estimator::Subspaces::Kind::kAuto);
  EXPECT_EQ(spec.critic_holdout, 0.0);  // before the held-out set existed
  EXPECT_FALSE(spec.critic_shrink);
  EXPECT_EQ(spec.critic_action_units, estimator::ActionUnits::kRaw);  // before policy units
  EXPECT_EQ(spec.partition_tau, 2.0);                                 // before tau 3
  nlohmann::json unset = old;
  unset["gamma"] = -1.0;
  unset["baseline"] = "";
  from_json(unset, spec);
  EXPECT_FALSE(spec.gamma.has_value());
  EXPECT_FALSE(spec.baseline.has_value());

  nlohmann::json bad = RunSpec{};
  bad["total_steps"] = 5;  // a format 1 name in a format 2 file
  expect_error([&] { from_json(bad, spec); }, {"unknown configuration key 'total_steps'"});
  bad = RunSpec{};
  bad["format"] = kRunSpecFormat + 1;
  expect_error([&] { from_json(bad, spec); }, {"format 3", "newer"});
  bad = RunSpec{};
  bad["epochs"] = "ten";
  expect_error([&] { from_json(bad, spec); }, {"epochs", "not an integer"});
}

}  // namespace
}  // namespace posa::algo
