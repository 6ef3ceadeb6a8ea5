// Tests for the many-agent point-mass task (docs/ENVIRONMENTS.md, "Many-agent
// point mass"): id and option parsing, the dynamics and reward against the
// definition recomputed here, the closed-form returns of the straight-to-goal
// and zero policies, exits, the collision knob, save/load and the registry.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <span>
#include <string>
#include <vector>

#include "error_matchers.hpp"
#include "posa/core/rng.hpp"
#include "posa/env/check.hpp"
#include "posa/env/point_mass.hpp"
#include "posa/env/registry.hpp"
#include "posa/io/bytes.hpp"

namespace {

using posa::Index;
using posa::MatrixD;
using posa::Rng;
using posa::VectorD;
using posa::env::EnvArgs;
using posa::env::parse_point_mass;
using posa::env::PointMassEnv;
using posa::env::PointMassSpec;
using posa::env::StepResult;
using posa::testing::expect_error;

constexpr double kDt = 0.1;
constexpr double kTol = 0.1;

PointMassEnv make(const std::string& id, const EnvArgs& args = {}) {
  return PointMassEnv(parse_point_mass(id, args));
}

std::vector<double> obs_of(const PointMassEnv& env) {
  return std::vector<double>(static_cast<size_t>(env.obs_dim()));
}

std::span<const double> span_of(const VectorD& v) {
  return {v.data(), static_cast<size_t>(v.size())};
}

bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

// ---------------------------------------------------------------------------
// Parsing

TEST(PointMassParse, GoodIdsAndOptions) {
  const PointMassSpec s = parse_point_mass("PointMass-n20", {});
  EXPECT_EQ(s.agents, 20);
  EXPECT_EQ(s.collision, 0.0);
  EXPECT_EQ(s.radius, 0.2);
  EXPECT_EQ(s.horizon, 50);
  EXPECT_EQ(parse_point_mass("PointMass-n1", {}).agents, 1);
  EXPECT_EQ(parse_point_mass("PointMass-n1000", {}).agents, 1000);

  const PointMassSpec o =
      parse_point_mass("PointMass-n3", {{"collision", "0.5"}, {"radius", "0.3"}, {"horizon", "7"}});
  EXPECT_EQ(o.collision, 0.5);
  EXPECT_EQ(o.radius, 0.3);
  EXPECT_EQ(o.horizon, 7);

  // Options after a colon; args override them; id() reads back.
  const PointMassSpec c =
      parse_point_mass("PointMass-n4:collision=2,horizon=9", {{"horizon", "8"}});
  EXPECT_EQ(c.collision, 2.0);
  EXPECT_EQ(c.horizon, 8);
  EXPECT_EQ(PointMassEnv(c).id(), "PointMass-n4:collision=2,horizon=8");
  EXPECT_EQ(make("PointMass-n4").id(), "PointMass-n4");
  const PointMassSpec back = parse_point_mass(PointMassEnv(o).id(), {});
  EXPECT_EQ(back.collision, o.collision);
  EXPECT_EQ(back.radius, o.radius);
  EXPECT_EQ(back.horizon, o.horizon);
}

TEST(PointMassParse, BadIds) {
  for (const char* id : {"PointMass-n", "PointMass-nx", "PointMass-n-3", "PointMass-n3x",
                         "PointMass-3", "pointmass-n3"}) {
    SCOPED_TRACE(id);
    expect_error([&] { parse_point_mass(id, {}); }, {"PointMass-n<N>"});
  }
  expect_error([] { parse_point_mass("PointMass-n0", {}); }, {"PointMass-n0", "N must be 1..1000"});
  expect_error([] { parse_point_mass("PointMass-n1001", {}); }, {"N must be 1..1000"});
  expect_error([] { parse_point_mass("PointMass-n99999999999", {}); }, {"N must be 1..1000"});
  expect_error([] { parse_point_mass("PointMass-n3:horizon", {}); }, {"'horizon'", "key=value"});
}

TEST(PointMassParse, BadOptionValuesAreOneLineErrors) {
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"collision", "-1"}, {"collision", "nan"}, {"collision", "inf"}, {"collision", "x"},
      {"radius", "0"},     {"radius", "-0.5"},   {"radius", "inf"},    {"horizon", "0"},
      {"horizon", "-2"},   {"horizon", "1.5"},   {"horizon", ""}};
  for (const auto& [key, value] : bad) {
    SCOPED_TRACE(key + "=" + value);
    const std::string msg = posa::testing::error_message([&] {
      parse_point_mass("PointMass-n3", {{key, value}});
    });
    EXPECT_EQ(msg.find('\n'), std::string::npos);
    for (const std::string& part : {std::string("PointMass-n3"), key, "'" + value + "'"})
      EXPECT_NE(msg.find(part), std::string::npos) << msg;
  }
  expect_error(
      [] {
        parse_point_mass("PointMass-n3", {{"speed", "1"}});
      },
      {"PointMass-n3", "unknown option 'speed'", "collision", "radius", "horizon"});
}

TEST(PointMassParse, OptionsHelpIsOneLineNamingEveryOption) {
  const std::string help = posa::env::point_mass_options_help();
  EXPECT_EQ(help.find('\n'), std::string::npos);
  for (const char* key : {"collision=", "radius=", "horizon="})
    EXPECT_NE(help.find(key), std::string::npos) << key;
}

// ---------------------------------------------------------------------------
// Sizes, partition, registry

TEST(PointMass, SizesBoundsAndTruePartition) {
  const PointMassEnv env = make("PointMass-n7");
  EXPECT_EQ(env.obs_dim(), 35);
  EXPECT_EQ(env.act_dim(), 14);
  EXPECT_EQ(env.horizon(), 50);
  EXPECT_EQ(env.default_discount(), 0.99);
  EXPECT_TRUE(env.action_low().isApprox(VectorD::Constant(14, -1.0)));
  EXPECT_TRUE(env.action_high().isApprox(VectorD::Constant(14, 1.0)));
  const auto p = env.true_partition();
  ASSERT_TRUE(p.has_value());
  ASSERT_EQ(p->num_blocks(), 7);
  for (int i = 0; i < 7; ++i) {
    EXPECT_TRUE(p->same_block(2 * i, 2 * i + 1)) << i;
    if (i > 0) {
      EXPECT_FALSE(p->same_block(2 * i, 2 * i - 1)) << i;
    }
  }
}

// Agent i's block {2i, 2i + 1} sees its own five values; a composite of
// two copies shifts them by the first copy's 15.
TEST(PointMass, ObservationBlocksAreEachAgentsOwnValues) {
  const PointMassEnv env = make("PointMass-n3");
  const auto blocks = env.observation_blocks();
  ASSERT_TRUE(blocks.has_value());
  EXPECT_EQ(*blocks, (std::vector<std::vector<int>>{
                         {0, 1, 2, 3, 4}, {5, 6, 7, 8, 9}, {10, 11, 12, 13, 14}}));
  const auto composite = posa::env::make_env("2x-PointMass-n3");
  const auto shifted = composite->observation_blocks();
  ASSERT_TRUE(shifted.has_value());
  ASSERT_EQ(shifted->size(), 6U);
  EXPECT_EQ((*shifted)[3], (std::vector<int>{15, 16, 17, 18, 19}));
  EXPECT_EQ(composite->true_partition()->blocks()[3], (std::vector<int>{6, 7}));
}

TEST(PointMass, TheRegistryListsAndMakesIt) {
  bool listed = false;
  for (const auto& info : posa::env::list_envs())
    if (info.id == "PointMass-n20") {
      listed = true;
      EXPECT_EQ(info.source, "posa");
      EXPECT_NE(info.options.find("collision="), std::string::npos);
    }
  EXPECT_TRUE(listed);
  const auto env = posa::env::make_env("PointMass-n12:collision=1.5", {{"radius", "0.4"}});
  EXPECT_EQ(env->act_dim(), 24);
  EXPECT_EQ(env->id(), "PointMass-n12:collision=1.5,radius=0.4");
  expect_error(
      [] {
        posa::env::make_env("PointMass-n12", {{"colision", "1"}});
      },
      {"unknown option 'colision'"});
}

TEST(PointMass, CheckEnvPassesWithCollisions) {
  const auto r =
      posa::env::check_env(posa::env::env_factory("PointMass-n6:collision=1,radius=0.5"));
  for (const auto& c : r.checks)
    EXPECT_NE(c.verdict, posa::env::Verdict::kFail) << c.name << ": " << c.detail;
}

// ---------------------------------------------------------------------------
// Dynamics and reward against the definition

// One step of the definition, recomputed from positions, goals and exits:
// moves and exits the agents in place and returns the reward.
double reference_step(const PointMassSpec& spec, MatrixD& pos, const MatrixD& goal,
                      std::vector<bool>& exited, const VectorD& action) {
  const Index n = pos.cols();
  for (Index i = 0; i < n; ++i) {
    if (exited[static_cast<size_t>(i)]) continue;
    double cx = std::clamp(action(2 * i), -1.0, 1.0);
    double cy = std::clamp(action(2 * i + 1), -1.0, 1.0);
    const double norm = std::sqrt(cx * cx + cy * cy);
    if (norm > 1.0) {
      cx /= norm;
      cy /= norm;
    }
    pos(0, i) += kDt * cx;
    pos(1, i) += kDt * cy;
    if ((pos.col(i) - goal.col(i)).norm() <= kTol) exited[static_cast<size_t>(i)] = true;
  }
  double total = 0.0;
  for (Index i = 0; i < n; ++i) {
    if (exited[static_cast<size_t>(i)]) continue;
    double r = -(pos.col(i) - goal.col(i)).norm();
    for (Index j = 0; j < n; ++j) {
      if (j == i || exited[static_cast<size_t>(j)]) continue;
      const double d = (pos.col(i) - pos.col(j)).norm();
      if (d < spec.radius) r -= spec.collision * (1.0 - d / spec.radius);
    }
    total += r;
  }
  return total / static_cast<double>(n);
}

void expect_obs_matches(const std::vector<double>& obs, const MatrixD& pos, const MatrixD& goal,
                        const std::vector<bool>& exited) {
  for (Index i = 0; i < pos.cols(); ++i) {
    const double* o = obs.data() + 5 * i;
    EXPECT_NEAR(o[0], pos(0, i), 1e-12);
    EXPECT_NEAR(o[1], pos(1, i), 1e-12);
    EXPECT_NEAR(o[2], goal(0, i) - pos(0, i), 1e-12);
    EXPECT_NEAR(o[3], goal(1, i) - pos(1, i), 1e-12);
    EXPECT_EQ(o[4], exited[static_cast<size_t>(i)] ? 1.0 : 0.0);
  }
}

TEST(PointMass, ResetDrawsPositionsAndGoalsInTheSquare) {
  PointMassEnv env = make("PointMass-n50");
  auto obs = obs_of(env);
  env.reset(3, obs);
  for (Index i = 0; i < 50; ++i) {
    EXPECT_LE(env.positions().col(i).cwiseAbs().maxCoeff(), 1.0);
    EXPECT_LE(env.goals().col(i).cwiseAbs().maxCoeff(), 1.0);
    EXPECT_GT((env.goals().col(i) - env.positions().col(i)).norm(), kTol);
  }
  expect_obs_matches(obs, env.positions(), env.goals(), std::vector<bool>(50, false));
  PointMassEnv other = make("PointMass-n50");
  auto obs2 = obs_of(other);
  other.reset(3, obs2);
  EXPECT_TRUE(same_bits(obs, obs2));
  other.reset(4, obs2);
  EXPECT_FALSE(same_bits(obs, obs2));
}

TEST(PointMass, StepsFollowTheDefinition) {
  for (const char* id : {"PointMass-n6", "PointMass-n6:collision=0.7,radius=0.6"}) {
    SCOPED_TRACE(id);
    const PointMassSpec spec = parse_point_mass(id, {});
    PointMassEnv env(spec);
    auto obs = obs_of(env);
    env.reset(11, obs);
    MatrixD pos = env.positions();
    const MatrixD goal = env.goals();
    std::vector<bool> exited(6, false);
    Rng rng(5);
    for (int t = 1; t <= spec.horizon; ++t) {
      VectorD a(12);
      for (Index d = 0; d < 12; ++d) a(d) = rng.uniform(-2.5, 2.5);
      const double expected = reference_step(spec, pos, goal, exited, a);
      const StepResult r = env.step(span_of(a), obs);
      EXPECT_NEAR(r.reward, expected, 1e-12) << "step " << t;
      expect_obs_matches(obs, pos, goal, exited);
      EXPECT_EQ(env.elapsed_steps(), t);
      if (r.terminated || r.truncated) {
        EXPECT_EQ(t, spec.horizon);
        EXPECT_TRUE(r.truncated);
        break;
      }
    }
  }
}

// ---------------------------------------------------------------------------
// Closed-form returns

// Steps the straight-to-goal agent needs: the first t with d0 - t dt <= tol.
int exit_step(double d0) {
  return static_cast<int>(std::ceil((d0 - kTol) / kDt));
}

// Its return: -(1/N) sum_i sum_{t=1}^{T_i - 1} (d0_i - t dt), T_i its exit step.
double straight_return(const std::vector<double>& d0) {
  double total = 0.0;
  for (const double d : d0) {
    const int k = exit_step(d) - 1;
    total += k * d - kDt * k * (k + 1) / 2.0;
  }
  return -total / static_cast<double>(d0.size());
}

std::vector<double> start_distances(const PointMassEnv& env) {
  std::vector<double> d0;
  for (Index i = 0; i < env.positions().cols(); ++i)
    d0.push_back((env.goals().col(i) - env.positions().col(i)).norm());
  return d0;
}

TEST(PointMass, StraightToGoalAtFullSpeedEarnsTheClosedFormReturn) {
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    SCOPED_TRACE(seed);
    PointMassEnv env = make("PointMass-n8");
    auto obs = obs_of(env);
    env.reset(seed, obs);
    const std::vector<double> d0 = start_distances(env);
    int last = 0;
    for (const double d : d0) {
      const double steps = (d - kTol) / kDt;
      ASSERT_GT(std::abs(steps - std::round(steps)), 1e-6) << "a start on an exit boundary";
      last = std::max(last, exit_step(d));
    }
    ASSERT_LT(last, env.horizon());
    double ret = 0.0;
    VectorD a(16);
    for (int t = 1;; ++t) {
      for (Index i = 0; i < 8; ++i) {
        const Eigen::Vector2d offset(obs[static_cast<size_t>(5 * i + 2)],
                                     obs[static_cast<size_t>(5 * i + 3)]);
        a.segment<2>(2 * i) = offset.normalized();
      }
      const StepResult r = env.step(span_of(a), obs);
      ret += r.reward;
      for (Index i = 0; i < 8; ++i)
        EXPECT_EQ(env.exited(static_cast<int>(i)), t >= exit_step(d0[static_cast<size_t>(i)]));
      if (r.terminated || r.truncated) {
        EXPECT_TRUE(r.terminated);
        EXPECT_FALSE(r.truncated);
        EXPECT_EQ(t, last);
        break;
      }
    }
    EXPECT_NEAR(ret, straight_return(d0), 1e-9);
  }
}

TEST(PointMass, TheZeroPolicyEarnsMinusTheHorizonTimesTheMeanDistance) {
  PointMassEnv env = make("PointMass-n10:horizon=30");
  auto obs = obs_of(env);
  env.reset(2, obs);
  double mean = 0.0;
  for (const double d : start_distances(env)) mean += d / 10.0;
  double ret = 0.0;
  const VectorD zero = VectorD::Zero(20);
  for (int t = 1; t <= 30; ++t) {
    const StepResult r = env.step(span_of(zero), obs);
    ret += r.reward;
    EXPECT_FALSE(r.terminated);
    EXPECT_EQ(r.truncated, t == 30);
  }
  EXPECT_NEAR(ret, -30.0 * mean, 1e-9);
  expect_error([&] { env.step(span_of(zero), obs); }, {"PointMass-n10", "after the episode ended"});
}

// ---------------------------------------------------------------------------
// Exits and coupling

TEST(PointMass, AnExitedAgentStopsAndItsActionsNoLongerMatter) {
  PointMassEnv a = make("PointMass-n2");
  PointMassEnv b = make("PointMass-n2");
  auto oa = obs_of(a), ob = obs_of(b);
  a.reset(7, oa);
  b.reset(7, ob);
  const int steps = exit_step(start_distances(a)[0]);
  VectorD act = VectorD::Zero(4);
  for (int t = 1; t <= steps; ++t) {
    act.head<2>() = Eigen::Vector2d(oa[2], oa[3]).normalized();
    a.step(span_of(act), oa);
    b.step(span_of(act), ob);
  }
  ASSERT_TRUE(a.exited(0));
  EXPECT_FALSE(a.exited(1));
  EXPECT_EQ(oa[4], 1.0);
  const Eigen::Vector2d frozen = a.positions().col(0);
  for (int t = 0; t < 5; ++t) {
    VectorD other = act;
    other.head<2>() = Eigen::Vector2d(1.0, -1.0);
    const StepResult ra = a.step(span_of(act), oa);
    const StepResult rb = b.step(span_of(other), ob);
    EXPECT_EQ(ra.reward, rb.reward);
    EXPECT_TRUE(same_bits(oa, ob));
    EXPECT_TRUE(a.positions().col(0) == frozen);
  }
}

// r(x, y) + r(x', y') - r(x, y') - r(x', y) for agent 0's actions x, x' and
// agent 1's y, y' from the same start: zero when the reward is a sum of
// per-agent terms that each depend on their own agent's action only.
double interaction(const std::string& id) {
  const auto reward = [&](const Eigen::Vector2d& x, const Eigen::Vector2d& y) {
    PointMassEnv env = make(id);
    auto obs = obs_of(env);
    env.reset(9, obs);
    VectorD act(4);
    act << x, y;
    return env.step(span_of(act), obs).reward;
  };
  const Eigen::Vector2d x(1, 0), x2(-1, 0.5), y(0, 1), y2(-0.5, -1);
  return reward(x, y) + reward(x2, y2) - reward(x, y2) - reward(x2, y);
}

TEST(PointMass, TheCollisionKnobCouplesTheAgents) {
  // A radius of 3 spans the whole square, so every pair is penalised.
  EXPECT_NEAR(interaction("PointMass-n2:radius=3"), 0.0, 1e-12);
  EXPECT_GT(std::abs(interaction("PointMass-n2:radius=3,collision=1")), 1e-3);
}

// ---------------------------------------------------------------------------
// Episode mechanics and state

TEST(PointMass, StepBeforeResetAndBadActionsAreErrors) {
  PointMassEnv env = make("PointMass-n3");
  auto obs = obs_of(env);
  expect_error([&] { env.step(span_of(VectorD::Zero(6)), obs); }, {"PointMass-n3", "before reset"});
  env.reset(1, obs);
  expect_error([&] { env.step(span_of(VectorD::Zero(5)), obs); }, {"PointMass-n3"});
  VectorD nan = VectorD::Zero(6);
  nan(4) = std::nan("");
  expect_error([&] { env.step(span_of(nan), obs); }, {"PointMass-n3"});
  std::vector<double> small(3);
  expect_error([&] { env.reset(1, small); }, {"PointMass-n3", "expected 15"});
}

TEST(PointMass, SaveAndLoadResumeBitIdentically) {
  PointMassEnv a = make("PointMass-n5:collision=1,radius=0.8");
  auto oa = obs_of(a);
  a.reset(21, oa);
  Rng rng(3);
  VectorD act(10);
  const auto random_action = [&] {
    for (Index d = 0; d < 10; ++d) act(d) = rng.uniform(-1.0, 1.0);
  };
  for (int t = 0; t < 6; ++t) {
    random_action();
    a.step(span_of(act), oa);
  }
  posa::io::ByteWriter out;
  a.save_state(out);
  PointMassEnv b = make("PointMass-n5:collision=1,radius=0.8");
  posa::io::ByteReader in(out.bytes(), "state");
  b.load_state(in);
  EXPECT_EQ(b.elapsed_steps(), 6);
  auto ob = obs_of(b);
  for (int t = 0; t < 20; ++t) {
    random_action();
    const StepResult ra = a.step(span_of(act), oa);
    const StepResult rb = b.step(span_of(act), ob);
    EXPECT_EQ(std::memcmp(&ra.reward, &rb.reward, sizeof(double)), 0);
    EXPECT_TRUE(same_bits(oa, ob));
    EXPECT_EQ(ra.terminated, rb.terminated);
    EXPECT_EQ(ra.truncated, rb.truncated);
    if (ra.terminated || ra.truncated) break;
  }
  PointMassEnv c = make("PointMass-n5");
  posa::io::ByteReader in2(out.bytes(), "state");
  expect_error([&] { c.load_state(in2); }, {"saved state of PointMass-n5:collision=1"});
}

}  // namespace
