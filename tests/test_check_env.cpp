// posa check-env's checks (posa/env/check.hpp): every built-in task keeps
// the contract, and a task with one deliberate fault fails exactly the
// check of that fault.

#include <gtest/gtest.h>

#include <memory>
#include <set>

#include "broken_env.hpp"
#include "posa/env/check.hpp"
#include "posa/env/registry.hpp"

namespace posa {
namespace {

using testing::BrokenEnv;
using testing::Fault;

env::EnvFactory broken(Fault fault) {
  return [fault] { return std::make_unique<BrokenEnv>(fault); };
}

std::set<std::string> failed(const env::CheckReport& r) {
  const auto names = r.failures();
  return {names.begin(), names.end()};
}

std::string describe(const env::CheckReport& r) {
  std::string s;
  for (const auto& c : r.checks)
    s += std::string(env::verdict_name(c.verdict)) + " " + c.name + ": " + c.detail + "\n";
  return s;
}

TEST(CheckEnv, ReportsEveryCheckInOrder) {
  const env::CheckReport r = env::check_env(broken(Fault::kNone));
  ASSERT_EQ(r.checks.size(), env::check_names().size());
  for (std::size_t i = 0; i < r.checks.size(); ++i)
    EXPECT_EQ(r.checks[i].name, env::check_names()[i]);
  EXPECT_EQ(r.id, "Broken-v0");
}

TEST(CheckEnv, ATaskWithoutFaultsPassesEveryCheck) {
  const env::CheckReport r = env::check_env(broken(Fault::kNone));
  EXPECT_TRUE(r.passed()) << describe(r);
  for (const auto& c : r.checks) EXPECT_EQ(c.verdict, env::Verdict::kPass) << describe(r);
}

struct FaultCase {
  Fault fault;
  std::string check;  // the one check it must fail
};

class CheckEnvFault : public ::testing::TestWithParam<FaultCase> {};

TEST_P(CheckEnvFault, FailsExactlyTheCheckItBreaks) {
  const env::CheckReport r = env::check_env(broken(GetParam().fault));
  EXPECT_FALSE(r.passed());
  EXPECT_EQ(failed(r), std::set<std::string>{GetParam().check}) << describe(r);
  for (const auto& c : r.checks)
    if (c.verdict == env::Verdict::kFail) {
      EXPECT_FALSE(c.detail.empty());
    }
}

INSTANTIATE_TEST_SUITE_P(
    Faults, CheckEnvFault,
    ::testing::Values(FaultCase{Fault::kBounds, "sizes and bounds"},
                      FaultCase{Fault::kSeedIgnored, "reset is reproducible"},
                      FaultCase{Fault::kNanObservation, "observations finite"},
                      FaultCase{Fault::kNoTruncation, "truncation at the horizon"},
                      FaultCase{Fault::kBothFlags, "terminated xor truncated"},
                      FaultCase{Fault::kStateLost, "state save and load"},
                      FaultCase{Fault::kAcceptsBadActions, "bad actions refused"},
                      FaultCase{Fault::kNoClipping, "actions clipped"},
                      FaultCase{Fault::kBadPartition, "true partition"}));

TEST(CheckEnv, WrongSizesStopTheOtherChecks) {
  const env::CheckReport r = env::check_env(broken(Fault::kBounds));
  EXPECT_NE(r.checks[0].detail.find("action dim 1"), std::string::npos) << r.checks[0].detail;
  for (std::size_t i = 1; i < r.checks.size(); ++i)
    EXPECT_EQ(r.checks[i].verdict, env::Verdict::kSkip);
}

TEST(CheckEnv, ATaskThatCannotBeMadeFailsWithItsMessage) {
  const env::CheckReport r =
      env::check_env([]() -> std::unique_ptr<env::Env> { throw Error("no such robot"); });
  EXPECT_FALSE(r.passed());
  ASSERT_EQ(r.checks.size(), 1U);
  EXPECT_NE(r.checks[0].detail.find("no such robot"), std::string::npos);
}

TEST(CheckEnv, IsReproducible) {
  const env::CheckReport a = env::check_env(env::env_factory("Hopper-v4"));
  const env::CheckReport b = env::check_env(env::env_factory("Hopper-v4"));
  ASSERT_EQ(a.checks.size(), b.checks.size());
  for (std::size_t i = 0; i < a.checks.size(); ++i)
    EXPECT_EQ(a.checks[i].detail, b.checks[i].detail);
}

// Every id posa lists.
class CheckBuiltin : public ::testing::TestWithParam<std::string> {};

TEST_P(CheckBuiltin, KeepsTheContract) {
  const env::CheckReport r = env::check_env(env::env_factory(GetParam()));
  EXPECT_TRUE(r.passed()) << describe(r);
}

std::vector<std::string> builtin_ids() {
  std::vector<std::string> ids;
  for (const auto& info : env::list_envs())
    if (info.source == "posa") ids.push_back(info.id);
  return ids;
}

INSTANTIATE_TEST_SUITE_P(Builtins, CheckBuiltin, ::testing::ValuesIn(builtin_ids()),
                         [](const ::testing::TestParamInfo<std::string>& info) {
                           std::string name;
                           for (char c : info.param)
                             name += std::isalnum(static_cast<unsigned char>(c)) ? c : '_';
                           return name;
                         });

TEST(CheckEnv, TheQuadraticTaskReachesItsHorizonAndTheHopperSaysWhyNot) {
  const env::CheckReport q = env::check_env(env::env_factory("Quadratic-m6-k2"));
  EXPECT_EQ(q.checks[3].verdict, env::Verdict::kPass) << describe(q);
  const env::CheckReport h = env::check_env(env::env_factory("Hopper-v4"));
  if (h.checks[3].verdict == env::Verdict::kSkip) {
    EXPECT_NE(h.checks[3].detail.find("terminated before the horizon"), std::string::npos);
  }
}

}  // namespace
}  // namespace posa

namespace posa {
namespace {

// Without termination the locomotion tasks reach their horizon, so the
// truncation check runs instead of being skipped.
TEST(CheckEnv, LocomotionWithoutTerminationTruncatesAtTheHorizon) {
  for (const char* id : {"Hopper-v4", "Walker2d-v4"}) {
    const env::CheckReport r =
        env::check_env(env::env_factory(std::string(id) + ":terminate_when_unhealthy=false"));
    EXPECT_TRUE(r.passed()) << describe(r);
    EXPECT_EQ(r.checks[3].verdict, env::Verdict::kPass) << describe(r);
  }
}

}  // namespace
}  // namespace posa
