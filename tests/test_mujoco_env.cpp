// MuJoCo tasks against the published definitions: the models reproduce the
// benchmark's dynamics fixtures, and observation, reward, termination and
// reset follow the Gymnasium v4 tasks (docs/ENVIRONMENTS.md).

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <tuple>

#include "error_matchers.hpp"
#include "posa/core/error.hpp"
#include "posa/env/composite.hpp"
#include "posa/env/mujoco/locomotion.hpp"
#include "posa/env/registry.hpp"
#include "posa/io/bytes.hpp"
#include "random_action.hpp"

namespace posa::env {
namespace {

struct ModelFigures {
  const char* id;
  const char* file;
  const char* fixture;
  int nq, nv, nu;
  double mass;
  std::vector<double> gears;
  double timestep;
  int frame_skip;
  Index obs_dim;
  double ctrl_bound;
};

const std::vector<ModelFigures>& figures() {
  static const std::vector<ModelFigures> f{
      {"Hopper-v4",
       "hopper.xml",
       "hopper_qpos.json",
       6,
       6,
       3,
       15.82,
       {200, 200, 200},
       0.002,
       4,
       11,
       1.0},
      {"Walker2d-v4", "walker2d.xml", "walker2d_qpos.json", 9, 9, 6, 23.68,
       std::vector<double>(6, 100.0), 0.002, 4, 17, 1.0},
      {"HalfCheetah-v4",
       "half_cheetah.xml",
       "half_cheetah_qpos.json",
       9,
       9,
       6,
       14.0,
       {120, 90, 60, 120, 60, 30},
       0.01,
       5,
       17,
       1.0},
      {"Ant-v4", "ant.xml", "ant_qpos.json", 15, 14, 8, 0.911, std::vector<double>(8, 150.0), 0.01,
       5, 27, 1.0},
      {"Humanoid-v4",
       "humanoid.xml",
       "humanoid_qpos.json",
       24,
       23,
       17,
       42.12,
       {100, 100, 100, 100, 100, 300, 200, 100, 100, 300, 200, 25, 25, 25, 25, 25, 25},
       0.003,
       5,
       376,
       0.4},
  };
  return f;
}

using testing::random_action;

TEST(MujocoModels, PublishedFigures) {
  for (const auto& f : figures()) {
    SCOPED_TRACE(f.id);
    auto m = load_model(model_dir() + "/" + f.file);
    EXPECT_EQ(m->nq, f.nq);
    EXPECT_EQ(m->nv, f.nv);
    EXPECT_EQ(m->nu, f.nu);
    double mass = 0.0;
    for (int b = 0; b < m->nbody; ++b) mass += m->body_mass[b];
    EXPECT_NEAR(mass, f.mass, 0.01);
    ASSERT_EQ(static_cast<size_t>(m->nu), f.gears.size());
    for (int j = 0; j < m->nu; ++j) {
      EXPECT_DOUBLE_EQ(m->actuator_gear[6 * j], f.gears[static_cast<size_t>(j)]);
      EXPECT_DOUBLE_EQ(m->actuator_ctrlrange[2 * j], -f.ctrl_bound);
      EXPECT_DOUBLE_EQ(m->actuator_ctrlrange[2 * j + 1], f.ctrl_bound);
    }
    EXPECT_DOUBLE_EQ(m->opt.timestep, f.timestep);
  }
}

// The fixtures are the published models' qpos after each of 100 env steps
// under a(t, j) = 0.8 sin(0.37 t + 1.3 j); see tests/data/fixtures/README.md.
TEST(MujocoModels, ReproduceBenchmarkDynamicsFixtures) {
  for (const auto& f : figures()) {
    SCOPED_TRACE(f.id);
    std::ifstream in(std::string(POSA_TEST_DATA_DIR) + "/fixtures/" + f.fixture);
    ASSERT_TRUE(in.good());
    const auto fixture = nlohmann::json::parse(in);
    ASSERT_EQ(fixture["frame_skip"].get<int>(), f.frame_skip);
    auto model = load_model(model_dir() + "/" + f.file);
    const mjModel* m = model.get();
    mjData* d = mj_makeData(m);
    mj_resetData(m, d);
    double worst = 0.0;
    int first_bad = -1;
    const auto& qpos = fixture["qpos"];
    for (int t = 0; t < static_cast<int>(qpos.size()); ++t) {
      for (int j = 0; j < m->nu; ++j) {
        // Rounded products, as the fixture's recorder computed them: a fused
        // multiply-add (-march=native) would change the last bit of the
        // control, which the chaotic dynamics amplify to ~1e-7 in 100 steps.
        volatile double a = 0.37 * t;
        volatile double b = 1.3 * j;
        d->ctrl[j] = std::clamp(0.8 * std::sin(a + b), m->actuator_ctrlrange[2 * j],
                                m->actuator_ctrlrange[2 * j + 1]);
      }
      for (int s = 0; s < f.frame_skip; ++s) mj_step(m, d);
      for (int i = 0; i < m->nq; ++i) {
        const double dev = std::abs(d->qpos[i] - qpos[t][i].get<double>());
        if (dev > 1e-6 && first_bad < 0) first_bad = t;
        worst = std::max(worst, dev);
      }
    }
    mj_deleteData(d);
    std::printf("[ fixture  ] %-15s max |qpos - published| over 100 steps: %.2e\n", f.id, worst);
    EXPECT_LT(worst, 1e-6) << "first deviating step " << first_bad;
  }
}

TEST(MujocoEnv, SizesAndBounds) {
  for (const auto& f : figures()) {
    SCOPED_TRACE(f.id);
    auto e = make_env(f.id);
    EXPECT_EQ(e->obs_dim(), f.obs_dim);
    EXPECT_EQ(e->act_dim(), f.nu);
    EXPECT_EQ(e->horizon(), 1000);
    EXPECT_FALSE(e->true_partition().has_value());
    EXPECT_NE(e->model_xml().find(f.file), std::string::npos);
    auto* me = dynamic_cast<MujocoEnv*>(e.get());
    ASSERT_NE(me, nullptr);
    EXPECT_EQ(me->frame_skip(), f.frame_skip);
    EXPECT_DOUBLE_EQ(me->dt(), f.frame_skip * f.timestep);
    std::vector<double> obs(static_cast<size_t>(e->obs_dim()));
    e->reset(1, obs);
    for (double v : obs) EXPECT_TRUE(std::isfinite(v));
  }
}

// Recomputes observation and reward of each step from the simulator state,
// independently of the task classes.
TEST(MujocoEnv, ObservationAndRewardFollowTheDefinitions) {
  for (const auto& f : figures()) {
    SCOPED_TRACE(f.id);
    auto e = make_env(f.id);
    auto* me = dynamic_cast<MujocoEnv*>(e.get());
    const mjModel* m = me->model();
    const mjData* d = me->data();
    std::vector<double> obs(static_cast<size_t>(e->obs_dim()));
    e->reset(5, obs);
    Rng rng(9);
    const std::string id = f.id;
    const int torso = mj_name2id(m, mjOBJ_BODY, "torso");
    auto marker = [&] {
      if (id == "Ant-v4") return d->xpos[3 * torso];
      if (id == "Humanoid-v4") {
        double num = 0, den = 0;
        for (int b = 0; b < m->nbody; ++b) {
          num += m->body_mass[b] * d->xipos[3 * b];
          den += m->body_mass[b];
        }
        return num / den;
      }
      return d->qpos[0];
    };
    for (int t = 0; t < 20; ++t) {
      // Actions beyond the bounds check that the cost uses the clipped control.
      std::vector<double> a = random_action(*e, rng, 1.5);
      const double before = marker();
      const StepResult r = e->step(a, obs);
      double ctrl_sq = 0.0;
      for (int j = 0; j < m->nu; ++j) {
        const double c = std::clamp(a[static_cast<size_t>(j)], -f.ctrl_bound, f.ctrl_bound);
        EXPECT_DOUBLE_EQ(d->ctrl[j], c);
        ctrl_sq += c * c;
      }
      const double vel = (marker() - before) / (f.frame_skip * f.timestep);
      double expected = 0.0;
      if (id == "Hopper-v4" || id == "Walker2d-v4") expected = vel + 1.0 - 1e-3 * ctrl_sq;
      if (id == "HalfCheetah-v4") expected = vel - 0.1 * ctrl_sq;
      if (id == "Ant-v4") expected = vel + 1.0 - 0.5 * ctrl_sq;
      if (id == "Humanoid-v4") expected = 1.25 * vel + 5.0 - 0.1 * ctrl_sq;
      EXPECT_NEAR(r.reward, expected, 1e-9) << "step " << t;

      // Observation layout: positions without x (Ant, Humanoid: without x, y), then velocities.
      const int skip = (id == "Ant-v4" || id == "Humanoid-v4") ? 2 : 1;
      size_t k = 0;
      for (int i = skip; i < m->nq; ++i) EXPECT_EQ(obs[k++], d->qpos[i]);
      const bool clip_vel = id == "Hopper-v4" || id == "Walker2d-v4";
      for (int i = 0; i < m->nv; ++i)
        EXPECT_EQ(obs[k++], clip_vel ? std::clamp(d->qvel[i], -10.0, 10.0) : d->qvel[i]);
      if (id == "Humanoid-v4") {
        for (int i = 0; i < 10 * m->nbody; ++i) EXPECT_EQ(obs[k++], d->cinert[i]);
        for (int i = 0; i < 6 * m->nbody; ++i) EXPECT_EQ(obs[k++], d->cvel[i]);
        for (int i = 0; i < m->nv; ++i) EXPECT_EQ(obs[k++], d->qfrc_actuator[i]);
        for (int i = 0; i < 6 * m->nbody; ++i) EXPECT_EQ(obs[k++], d->cfrc_ext[i]);
      }
      EXPECT_EQ(k, obs.size());
      if (r.terminated) break;
    }
  }
}

TEST(MujocoEnv, HumanoidObservesContactForces) {
  // cfrc_ext is only filled by mj_rnePostConstraint; once the feet touch the
  // floor the observation must carry non-zero contact forces.
  auto e = make_env("Humanoid-v4");
  std::vector<double> obs(376);
  e->reset(3, obs);
  std::vector<double> zero(17, 0.0);
  for (int t = 0; t < 10; ++t) e->step(zero, obs);
  double contact = 0.0;
  for (size_t i = 376 - 84; i < 376; ++i) contact += std::abs(obs[i]);
  EXPECT_GT(contact, 1.0);
}

// Puts the robot into a state and checks termination after one step.
bool terminates_from(const std::string& id, const std::function<void(VectorD&, VectorD&)>& edit) {
  auto e = make_env(id);
  auto* me = dynamic_cast<MujocoEnv*>(e.get());
  std::vector<double> obs(static_cast<size_t>(e->obs_dim()));
  e->reset(0, obs);
  VectorD qpos = Eigen::Map<const VectorD>(me->data()->qpos, me->model()->nq);
  VectorD qvel = Eigen::Map<const VectorD>(me->data()->qvel, me->model()->nv);
  edit(qpos, qvel);
  me->set_state(qpos, qvel);
  std::vector<double> zero(static_cast<size_t>(e->act_dim()), 0.0);
  return e->step(zero, obs).terminated;
}

TEST(MujocoEnv, TerminationConditionsFire) {
  auto none = [](VectorD&, VectorD&) {};
  // Hopper: z <= 0.7, angle outside (-0.2, 0.2), qpos[2:] or qvel outside (-100, 100).
  EXPECT_FALSE(terminates_from("Hopper-v4", none));
  EXPECT_TRUE(terminates_from("Hopper-v4", [](VectorD& q, VectorD&) { q[1] = 0.6; }));
  EXPECT_TRUE(terminates_from("Hopper-v4", [](VectorD& q, VectorD&) { q[2] = 0.3; }));
  EXPECT_TRUE(terminates_from("Hopper-v4", [](VectorD& q, VectorD&) { q[2] = -0.3; }));
  EXPECT_TRUE(terminates_from("Hopper-v4", [](VectorD&, VectorD& v) { v[0] = 150.0; }));
  // Walker2d: z outside (0.8, 2.0), angle outside (-1, 1).
  EXPECT_FALSE(terminates_from("Walker2d-v4", none));
  EXPECT_TRUE(terminates_from("Walker2d-v4", [](VectorD& q, VectorD&) { q[1] = 0.7; }));
  EXPECT_TRUE(terminates_from("Walker2d-v4", [](VectorD& q, VectorD&) { q[1] = 2.1; }));
  EXPECT_TRUE(terminates_from("Walker2d-v4", [](VectorD& q, VectorD&) { q[2] = 1.2; }));
  EXPECT_TRUE(terminates_from("Walker2d-v4", [](VectorD& q, VectorD&) { q[2] = -1.2; }));
  // Ant: torso z outside [0.2, 1.0].
  EXPECT_FALSE(terminates_from("Ant-v4", none));
  EXPECT_TRUE(terminates_from("Ant-v4", [](VectorD& q, VectorD&) { q[2] = 1.1; }));
  {
    // Pushed into the floor, the contact lifts the torso back above 0.2
    // within one step, so check the health test at the state itself.
    AntEnv ant;
    std::vector<double> obs(27);
    ant.reset(0, obs);
    VectorD q = Eigen::Map<const VectorD>(ant.data()->qpos, 15);
    q[2] = 0.19;
    ant.set_state(q, VectorD::Zero(14));
    EXPECT_FALSE(ant.is_healthy());
    q[2] = 0.21;
    ant.set_state(q, VectorD::Zero(14));
    EXPECT_TRUE(ant.is_healthy());
  }
  // Humanoid: z outside (1.0, 2.0).
  EXPECT_FALSE(terminates_from("Humanoid-v4", none));
  EXPECT_TRUE(terminates_from("Humanoid-v4", [](VectorD& q, VectorD&) { q[2] = 0.9; }));
  EXPECT_TRUE(terminates_from("Humanoid-v4", [](VectorD& q, VectorD&) { q[2] = 2.1; }));
  // HalfCheetah never terminates, even upside down.
  EXPECT_FALSE(terminates_from("HalfCheetah-v4", [](VectorD& q, VectorD&) { q[2] = 3.0; }));
}

TEST(MujocoEnv, AntUnhealthyWhenStateNotFinite) {
  AntEnv ant;
  std::vector<double> obs(27);
  ant.reset(0, obs);
  EXPECT_TRUE(ant.is_healthy());
  VectorD qpos = Eigen::Map<const VectorD>(ant.data()->qpos, 15);
  VectorD qvel = Eigen::Map<const VectorD>(ant.data()->qvel, 14);
  qvel[4] = std::numeric_limits<double>::infinity();
  Eigen::Map<VectorD>(ant.data()->qvel, 14) = qvel;  // no mj_forward: keep the value as it is
  EXPECT_FALSE(ant.is_healthy());
}

TEST(MujocoEnv, HalfCheetahTruncatesAtTheHorizon) {
  auto e = make_env("HalfCheetah-v4");
  std::vector<double> obs(17);
  e->reset(2, obs);
  Rng rng(1);
  for (int t = 1; t <= 1000; ++t) {
    const StepResult r = e->step(random_action(*e, rng), obs);
    ASSERT_FALSE(r.terminated);
    ASSERT_EQ(r.truncated, t == 1000) << "step " << t;
  }
}

TEST(MujocoEnv, ResetNoiseFollowsTheDefinition) {
  struct Case {
    const char* id;
    double c;
    bool gaussian_qvel;
  };
  for (const Case& cs : {Case{"Hopper-v4", 5e-3, false}, Case{"Walker2d-v4", 5e-3, false},
                         Case{"HalfCheetah-v4", 0.1, true}, Case{"Ant-v4", 0.1, true},
                         Case{"Humanoid-v4", 1e-2, false}}) {
    SCOPED_TRACE(cs.id);
    auto e = make_env(cs.id);
    auto* me = dynamic_cast<MujocoEnv*>(e.get());
    const mjModel* m = me->model();
    std::vector<double> obs(static_cast<size_t>(e->obs_dim()));
    double max_qpos_dev = 0.0, max_qvel = 0.0, sum_sq = 0.0;
    long n = 0;
    for (std::uint64_t seed = 0; seed < 200; ++seed) {
      e->reset(seed, obs);
      for (int i = 0; i < m->nq; ++i) {
        // MuJoCo renormalises a free joint's quaternion (qpos[3:7]) in place.
        const bool quaternion = m->jnt_type[0] == mjJNT_FREE && i >= 3 && i < 7;
        if (!quaternion)
          max_qpos_dev = std::max(max_qpos_dev, std::abs(me->data()->qpos[i] - m->qpos0[i]));
      }
      for (int i = 0; i < m->nv; ++i) {
        max_qvel = std::max(max_qvel, std::abs(me->data()->qvel[i]));
        sum_sq += me->data()->qvel[i] * me->data()->qvel[i];
        ++n;
      }
    }
    EXPECT_LE(max_qpos_dev, cs.c);
    EXPECT_GT(max_qpos_dev, 0.9 * cs.c);
    const double std_qvel = std::sqrt(sum_sq / static_cast<double>(n));
    if (cs.gaussian_qvel) {
      EXPECT_NEAR(std_qvel, cs.c, 0.1 * cs.c);  // ~2800 draws: 3 sigma is about 4% of c
      EXPECT_GT(max_qvel, 2.0 * cs.c);
    } else {
      EXPECT_LE(max_qvel, cs.c);
      EXPECT_NEAR(std_qvel, cs.c / std::sqrt(3.0), 0.1 * cs.c);
    }
  }
}

TEST(MujocoEnv, SameSeedSameTrajectory) {
  for (const char* id : {"Hopper-v4", "Ant-v4", "2x-Walker2d-v4"}) {
    SCOPED_TRACE(id);
    auto run = [&](std::uint64_t seed) {
      auto e = make_env(id);
      std::vector<double> obs(static_cast<size_t>(e->obs_dim())), trace;
      e->reset(seed, obs);
      trace = obs;
      Rng rng(4);
      for (int t = 0; t < 50; ++t) {
        const StepResult r = e->step(random_action(*e, rng), obs);
        trace.insert(trace.end(), obs.begin(), obs.end());
        trace.push_back(r.reward);
        if (r.terminated) break;
      }
      return trace;
    };
    EXPECT_EQ(run(17), run(17));  // bit-identical
    EXPECT_NE(run(17), run(18));
  }
}

// A saved episode holds the state and the position stage's results (the
// bytes of mjData before its contacts), not the whole buffer, whose
// constraint arrays are megabytes: the checkpoint of a Humanoid
// environment stays small; and a model with large textures (posa's now
// have a sky and a floor) saves no more than one without.
TEST(MujocoEnv, SavedStateIsTheStateNotTheWholeBuffer) {
  for (const char* id : {"Hopper-v4", "Humanoid-v4"}) {
    auto e = env::make_env(id);
    std::vector<double> obs(static_cast<size_t>(e->obs_dim()));
    e->reset(3, obs);
    io::ByteWriter out;
    e->save_state(out);
    EXPECT_LT(out.bytes().size(), 32U * 1024U) << id;
  }
  auto plain = env::make_env(
      "Hopper-v4", {{"xml_file", std::string(POSA_TEST_DATA_DIR) + "/hopper_long_thigh.xml"}});
  auto textured = env::make_env("Hopper-v4");
  std::vector<double> obs(11);
  plain->reset(3, obs);
  textured->reset(3, obs);
  io::ByteWriter a, b;
  plain->save_state(a);
  textured->save_state(b);
  EXPECT_EQ(a.bytes().size(), b.bytes().size());
}

TEST(MujocoEnv, BadActionsAreClearErrors) {
  auto e = make_env("Hopper-v4");
  std::vector<double> obs(11);
  e->reset(0, obs);
  auto message = [&](std::vector<double> a) {
    try {
      e->step(a, obs);
    } catch (const Error& err) {
      return std::string(err.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message({0.0, 0.0}).find("action has 2 values, expected 3"), std::string::npos);
  EXPECT_NE(message({0.0, std::nan(""), 0.0}).find("action[1] is not finite"), std::string::npos);
  EXPECT_NE(
      message({0.0, 0.0, std::numeric_limits<double>::infinity()}).find("action[2] is not finite"),
      std::string::npos);
  EXPECT_NE(message({0.0, 0.0, 0.0}).find("no error"), std::string::npos);
}

TEST(CompositeEnv, ConcatenatesCopiesAndSumsRewards) {
  auto composite = make_env("2x-Hopper-v4");
  ASSERT_EQ(composite->obs_dim(), 22);
  ASSERT_EQ(composite->act_dim(), 6);
  EXPECT_EQ(composite->id(), "2x-Hopper-v4");
  EXPECT_EQ(composite->true_partition()->to_string(), "0,1,2|3,4,5");
  // The copies are reset with consecutive draws of Rng(seed, 0xC0).
  HopperEnv a, b;
  Rng seeds(21, 0xC0);
  std::vector<double> obs(22), oa(11), ob(11);
  composite->reset(21, obs);
  a.reset(seeds.next_u64(), oa);
  b.reset(seeds.next_u64(), ob);
  Rng rng(8);
  for (int t = 0; t < 30; ++t) {
    std::vector<double> act = random_action(*composite, rng);
    const StepResult r = composite->step(act, obs);
    const StepResult ra = a.step(std::span<const double>(act).subspan(0, 3), oa);
    const StepResult rb = b.step(std::span<const double>(act).subspan(3, 3), ob);
    EXPECT_DOUBLE_EQ(r.reward, ra.reward + rb.reward);
    EXPECT_EQ(r.terminated, ra.terminated || rb.terminated);
    for (size_t i = 0; i < 11; ++i) {
      EXPECT_EQ(obs[i], oa[i]);
      EXPECT_EQ(obs[11 + i], ob[i]);
    }
    if (r.terminated) break;
  }
}

// independent=true: a copy that terminates is reset on its own with the
// next draw of Rng(seed, 0xC1) while the others go on, and the composite
// runs to its horizon. Replayed with two standalone copies.
TEST(CompositeEnv, IndependentCopiesResetOnTheirOwnAndRunToTheHorizon) {
  auto made = make_env("2x-Hopper-v4:independent=true");
  auto& composite = dynamic_cast<CompositeEnv&>(*made);
  EXPECT_TRUE(composite.independent());
  EXPECT_EQ(composite.true_partition()->to_string(), "0,1,2|3,4,5");
  HopperEnv a, b;
  Rng seeds(5, 0xC0), resets(5, 0xC1);
  std::vector<double> obs(22), oa(11), ob(11);
  composite.reset(5, obs);
  a.reset(seeds.next_u64(), oa);
  b.reset(seeds.next_u64(), ob);
  Rng rng(2);
  int own_resets = 0;
  double total = 0.0, replayed = 0.0;
  for (int t = 1; t <= 1000; ++t) {
    std::vector<double> act = random_action(composite, rng);
    for (int j = 0; j < 3; ++j) act[static_cast<size_t>(j)] = 1.0;  // copy 0 falls often
    const StepResult r = composite.step(act, obs);
    const StepResult ra = a.step(std::span<const double>(act).subspan(0, 3), oa);
    const StepResult rb = b.step(std::span<const double>(act).subspan(3, 3), ob);
    for (auto [done, env, o] : {std::tuple{ra.terminated || ra.truncated, &a, &oa},
                                std::tuple{rb.terminated || rb.truncated, &b, &ob}}) {
      if (!done) continue;
      env->reset(resets.next_u64(), *o);
      ++own_resets;
    }
    total += r.reward;
    replayed += ra.reward + rb.reward;
    ASSERT_FALSE(r.terminated) << "step " << t;
    ASSERT_EQ(r.truncated, t == 1000) << "step " << t;
    for (size_t i = 0; i < 11; ++i) {
      ASSERT_EQ(obs[i], oa[i]) << "step " << t;
      ASSERT_EQ(obs[11 + i], ob[i]) << "step " << t;
    }
  }
  EXPECT_EQ(total, replayed);
  EXPECT_GE(own_resets, 2);
  EXPECT_EQ(composite.copy_resets(), own_resets);
  testing::expect_error(
      [] { make_env("2x-Hopper-v4:independent=yes"); },
      {"composite '2x-Hopper-v4': option independent must be true or false, got 'yes'"});
}

TEST(CompositeEnv, EndsWhenAnyCopyTerminates) {
  auto made = make_env("3x-Hopper-v4");
  auto& composite = dynamic_cast<CompositeEnv&>(*made);
  std::vector<double> obs(33);
  composite.reset(1, obs);
  auto& second = dynamic_cast<MujocoEnv&>(composite.copy(1));
  VectorD qpos = Eigen::Map<const VectorD>(second.data()->qpos, 6);
  VectorD qvel = Eigen::Map<const VectorD>(second.data()->qvel, 6);
  qpos[2] = 0.5;  // torso tilted beyond 0.2 rad
  second.set_state(qpos, qvel);
  std::vector<double> zero(9, 0.0);
  EXPECT_TRUE(composite.step(zero, obs).terminated);
}

TEST(CompositeEnv, RefinesTheCopiesOwnBlocksAndRejectsBadCounts) {
  auto e = make_env("2x-Quadratic-m4-k2");
  const Partition inner = *make_env("Quadratic-m4-k2")->true_partition();
  const Partition p = *e->true_partition();
  EXPECT_EQ(p.num_blocks(), 2 * inner.num_blocks());
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) {
      EXPECT_EQ(p.same_block(i, j), inner.same_block(i, j));
      EXPECT_EQ(p.same_block(4 + i, 4 + j), inner.same_block(i, j));
      EXPECT_FALSE(p.same_block(i, 4 + j));
    }
  EXPECT_THROW(make_env("0x-Hopper-v4"), Error);
  EXPECT_THROW(make_env("65x-Hopper-v4"), Error);
}

TEST(Registry, UnknownIdsAndOptionsAreErrorsThatListWhatIsKnown) {
  try {
    make_env("Hoper-v4");
    FAIL() << "no error";
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("unknown environment 'Hoper-v4'"), std::string::npos);
    EXPECT_NE(msg.find("Hopper-v4"), std::string::npos);
    EXPECT_NE(msg.find("Quadratic-m<M>-k<K>"), std::string::npos);
  }
  EXPECT_THROW(make_env("Hopper-v4:noise=3"), Error);
  EXPECT_THROW(make_env("Hopper-v4", {{"noise", "3"}}), Error);
  EnvArgs args;
  EXPECT_THROW(parse_env_arg("novalue", args), Error);
  parse_env_arg("state=zero", args);
  EXPECT_EQ(args.at("state"), "zero");
  EXPECT_EQ(make_env("Quadratic-m6-k2", args)->obs_dim(), 6);
  for (const auto& info : list_envs()) EXPECT_NO_THROW(make_env(info.id)) << info.id;
}

}  // namespace
}  // namespace posa::env
