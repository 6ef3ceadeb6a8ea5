// The MuJoCo tasks' options (Gymnasium v5's names, locomotion_options.hpp):
// each changes what it should, checked against the simulator state; the
// defaults give the tasks as they were, bit for bit; bad input is a
// one-line error; and a user's model (xml_file) loads, runs and trains.

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>

#include "cli_runner.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/core/error.hpp"
#include "posa/env/composite.hpp"
#include "posa/env/mujoco/locomotion.hpp"
#include "posa/env/registry.hpp"
#include "random_action.hpp"
#include "small_spec.hpp"

namespace posa::env {
namespace {

namespace fs = std::filesystem;

const std::string kLongThigh = std::string(POSA_TEST_DATA_DIR) + "/hopper_long_thigh.xml";

MujocoEnv& mujoco(Env& e) {
  return dynamic_cast<MujocoEnv&>(e);
}

using testing::random_action;

// Observations, rewards and ends of `steps` steps under random actions,
// starting a new episode whenever one ends.
std::vector<double> trajectory(const std::string& id, int steps) {
  auto e = make_env(id);
  std::vector<double> obs(static_cast<size_t>(e->obs_dim()));
  std::vector<double> trace;
  std::uint64_t seed = 3;
  e->reset(seed, obs);
  Rng rng(12);
  for (int t = 0; t < steps; ++t) {
    const StepResult r = e->step(random_action(*e, rng, 1.2), obs);
    trace.insert(trace.end(), obs.begin(), obs.end());
    trace.insert(trace.end(), {r.reward, double(r.terminated), double(r.truncated)});
    if (r.terminated || r.truncated) e->reset(++seed, obs);
  }
  return trace;
}

// The message of the Error `make` throws ("no error" if none).
std::string error_of(const std::function<void()>& make) {
  try {
    make();
  } catch (const Error& e) {
    return e.what();
  }
  return "no error";
}

std::string env_error(const std::string& id) {
  return error_of([&] { make_env(id); });
}

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// A scratch directory of this process for model files.
fs::path scratch() {
  static const fs::path d = [] {
    const fs::path p = fs::temp_directory_path() / ("posa-options-" + std::to_string(::getpid()));
    fs::remove_all(p);
    fs::create_directories(p);
    return p;
  }();
  return d;
}

// Writes posa's model `file` with `from` replaced by `to` into the scratch
// directory as `name`; returns its path.
std::string edited_model(const std::string& file, const std::string& from, const std::string& to,
                         const std::string& name) {
  std::string xml = read_text(model_dir() + "/" + file);
  const auto at = xml.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) xml.replace(at, from.size(), to);
  const fs::path p = scratch() / name;
  std::ofstream(p) << xml;
  return p.string();
}

double squared(const mjtNum* v, int n) {
  double s = 0.0;
  for (int i = 0; i < n; ++i) s += v[i] * v[i];
  return s;
}

// --- defaults ------------------------------------------------------------------

TEST(LocomotionOptions, ExplicitDefaultsGiveTheSameTrajectoriesBitForBit) {
  const std::vector<std::pair<std::string, std::string>> cases{
      {"Hopper-v4",
       ":xml_file=hopper.xml,frame_skip=4,forward_reward_weight=1,ctrl_cost_weight=0.001,"
       "healthy_reward=1,healthy_z_range=0.7:inf,healthy_angle_range=-0.2:0.2,"
       "healthy_state_range=-100:100,reset_noise_scale=0.005,terminate_when_unhealthy=true"},
      {"Walker2d-v4",
       ":xml_file=walker2d.xml,frame_skip=4,forward_reward_weight=1,ctrl_cost_weight=1e-3,"
       "healthy_reward=1,healthy_z_range=0.8:2,healthy_angle_range=-1:1,reset_noise_scale=5e-3,"
       "terminate_when_unhealthy=1"},
      {"HalfCheetah-v4",
       ":xml_file=half_cheetah.xml,frame_skip=5,forward_reward_weight=1,ctrl_cost_weight=0.1,"
       "reset_noise_scale=0.1"},
      {"Ant-v4",
       ":xml_file=ant.xml,frame_skip=5,forward_reward_weight=1,ctrl_cost_weight=0.5,"
       "contact_cost_weight=0,healthy_reward=1,healthy_z_range=0.2:1,reset_noise_scale=0.1,"
       "terminate_when_unhealthy=true"},
      {"Humanoid-v4",
       ":xml_file=humanoid.xml,frame_skip=5,forward_reward_weight=1.25,ctrl_cost_weight=0.1,"
       "contact_cost_weight=0,healthy_reward=5,healthy_z_range=1:2,reset_noise_scale=0.01,"
       "terminate_when_unhealthy=true"},
  };
  for (const auto& [id, options] : cases) {
    SCOPED_TRACE(id);
    EXPECT_EQ(trajectory(id + options, 200), trajectory(id, 200));  // bit for bit
  }
  EXPECT_EQ(trajectory("2x-Ant-v4:contact_cost_weight=0,frame_skip=5", 100),
            trajectory("2x-Ant-v4", 100));
}

TEST(LocomotionOptions, TheIdAndModelPathStayWhatTheyWere) {
  auto plain = make_env("Hopper-v4");
  auto optioned = make_env("Hopper-v4:frame_skip=2,xml_file=hopper.xml");
  EXPECT_EQ(optioned->id(), "Hopper-v4");
  EXPECT_EQ(plain->model_xml(), model_dir() + "/hopper.xml");
  EXPECT_EQ(optioned->model_xml(), plain->model_xml());
  // One model per resolved path.
  EXPECT_EQ(mujoco(*optioned).model(), mujoco(*plain).model());
}

// --- reward weights -------------------------------------------------------------

// Steps `id` under random actions and checks each reward against
// `expected(velocity, |u|^2, env)` computed from the simulator.
void check_rewards(const std::string& id, const std::function<double(double)>& marker_of_x,
                   const std::function<double(double, double, MujocoEnv&)>& expected) {
  auto e = make_env(id);
  MujocoEnv& me = mujoco(*e);
  const mjData* d = me.data();
  std::vector<double> obs(static_cast<size_t>(e->obs_dim()));
  e->reset(4, obs);
  Rng rng(5);
  for (int t = 0; t < 30; ++t) {
    const double before = marker_of_x(d->qpos[0]);
    const StepResult r = e->step(random_action(*e, rng, 1.5), obs);
    const double dt = me.frame_skip() * me.model()->opt.timestep;
    const double velocity = (marker_of_x(d->qpos[0]) - before) / dt;
    const double u2 = squared(d->ctrl, me.model()->nu);
    EXPECT_NEAR(r.reward, expected(velocity, u2, me), 1e-9) << "step " << t;
    if (r.terminated) break;
  }
}

TEST(LocomotionOptions, RewardWeightsScaleTheirTerms) {
  const auto x = [](double qpos0) { return qpos0; };
  check_rewards("Hopper-v4:ctrl_cost_weight=0.25", x,
                [](double v, double u2, MujocoEnv&) { return v + 1.0 - 0.25 * u2; });
  check_rewards("Walker2d-v4:forward_reward_weight=2.5,healthy_reward=3", x,
                [](double v, double u2, MujocoEnv&) { return 2.5 * v + 3.0 - 1e-3 * u2; });
  check_rewards("HalfCheetah-v4:forward_reward_weight=-1,ctrl_cost_weight=0", x,
                [](double v, double, MujocoEnv&) { return -v; });
}

// Ant: weight * sum of clip(cfrc_ext, -1, 1)^2, from forces the test
// recomputes on its own copy of the simulator state.
TEST(LocomotionOptions, AntContactCostWeighsClippedContactForces) {
  auto e = make_env("Ant-v4:contact_cost_weight=0.01,ctrl_cost_weight=0,healthy_reward=0");
  MujocoEnv& me = mujoco(*e);
  const mjModel* m = me.model();
  mjData* mine = mj_makeData(m);
  std::vector<double> obs(static_cast<size_t>(e->obs_dim()));
  e->reset(2, obs);
  const int torso = mj_name2id(m, mjOBJ_BODY, "torso");
  Rng rng(3);
  int touching = 0;
  for (int t = 0; t < 40; ++t) {
    const double before = me.data()->xpos[3 * torso];
    const StepResult r = e->step(random_action(*e, rng), obs);
    mj_copyData(mine, m, me.data());
    mj_rnePostConstraint(m, mine);
    double cost = 0.0;
    for (int i = 0; i < 6 * m->nbody; ++i)
      cost += std::pow(std::clamp(mine->cfrc_ext[i], -1.0, 1.0), 2);
    touching += cost > 0.0;
    const double velocity = (me.data()->xpos[3 * torso] - before) / me.dt();
    EXPECT_NEAR(r.reward, velocity - 0.01 * cost, 1e-9) << "step " << t;
    if (r.terminated) break;
  }
  mj_deleteData(mine);
  EXPECT_GT(touching, 0);
}

// Humanoid: min(weight * sum of cfrc_ext^2, 10).
TEST(LocomotionOptions, HumanoidContactCostIsClippedAtTen) {
  for (const double w : {5e-7, 1.0}) {
    SCOPED_TRACE(w);
    std::ostringstream id;
    id << "Humanoid-v4:contact_cost_weight=" << w
       << ",ctrl_cost_weight=0,healthy_reward=0,forward_reward_weight=0";
    auto e = make_env(id.str());
    MujocoEnv& me = mujoco(*e);
    std::vector<double> obs(static_cast<size_t>(e->obs_dim()));
    e->reset(1, obs);
    std::vector<double> zero(17, 0.0);
    int clipped = 0, weighed = 0;   // steps whose cost is 10, or in (0, 10)
    for (int t = 0; t < 25; ++t) {  // the feet touch the floor from step 9 on
      const StepResult r = e->step(zero, obs);
      const double cost = std::min(w * squared(me.data()->cfrc_ext, 6 * me.model()->nbody), 10.0);
      EXPECT_NEAR(r.reward, -cost, 1e-9 * std::max(1.0, cost)) << "step " << t;
      clipped += r.reward == -10.0;
      weighed += cost > 0.0 && cost < 10.0;
    }
    EXPECT_GT(w == 1.0 ? clipped : weighed, 0);
  }
}

// --- frame skip and reset noise ---------------------------------------------------

TEST(LocomotionOptions, FrameSkipAdvancesThatManySimulatorSteps) {
  for (const int k : {1, 2, 7}) {
    SCOPED_TRACE(k);
    auto e = make_env("Hopper-v4:frame_skip=" + std::to_string(k));
    MujocoEnv& me = mujoco(*e);
    const mjModel* m = me.model();
    EXPECT_DOUBLE_EQ(me.dt(), k * m->opt.timestep);
    std::vector<double> obs(11);
    e->reset(6, obs);
    mjData* mine = mj_makeData(m);
    Rng rng(2);
    for (int t = 1; t <= 5; ++t) {
      mj_copyData(mine, m, me.data());
      const std::vector<double> a = random_action(*e, rng);
      e->step(a, obs);
      for (int j = 0; j < m->nu; ++j) mine->ctrl[j] = a[static_cast<size_t>(j)];
      for (int s = 0; s < k; ++s) mj_step(m, mine);
      EXPECT_NEAR(me.data()->time, t * k * m->opt.timestep, 1e-12);
      for (int i = 0; i < m->nq; ++i) EXPECT_EQ(me.data()->qpos[i], mine->qpos[i]);
    }
    mj_deleteData(mine);
  }
}

TEST(LocomotionOptions, ZeroResetNoiseStartsAtTheModelsInitialState) {
  for (const auto& id : locomotion_ids()) {
    SCOPED_TRACE(id);
    auto e = make_env(id + ":reset_noise_scale=0");
    MujocoEnv& me = mujoco(*e);
    std::vector<double> obs(static_cast<size_t>(e->obs_dim()));
    for (std::uint64_t seed : {0, 9}) {
      e->reset(seed, obs);
      for (int i = 0; i < me.model()->nq; ++i) EXPECT_EQ(me.data()->qpos[i], me.model()->qpos0[i]);
      for (int i = 0; i < me.model()->nv; ++i) EXPECT_EQ(me.data()->qvel[i], 0.0);
    }
  }
}

TEST(LocomotionOptions, ResetNoiseScaleBoundsTheUniformNoise) {
  auto e = make_env("Hopper-v4:reset_noise_scale=0.2");
  MujocoEnv& me = mujoco(*e);
  std::vector<double> obs(11);
  double worst = 0.0;
  for (std::uint64_t seed = 0; seed < 50; ++seed) {
    e->reset(seed, obs);
    for (int i = 0; i < 6; ++i) {
      worst = std::max(worst, std::abs(me.data()->qpos[i] - me.model()->qpos0[i]));
      worst = std::max(worst, std::abs(me.data()->qvel[i]));
    }
  }
  EXPECT_LE(worst, 0.2);
  EXPECT_GT(worst, 0.18);
}

// --- health and termination -------------------------------------------------------

// Whether task `id` is healthy at the reset state edited by `edit`.
bool healthy_at(const std::string& id, const std::function<void(VectorD&, VectorD&)>& edit) {
  auto e = make_env(id);
  auto& le = dynamic_cast<LocomotionEnv&>(*e);
  std::vector<double> obs(static_cast<size_t>(e->obs_dim()));
  e->reset(0, obs);
  VectorD qpos = Eigen::Map<const VectorD>(le.data()->qpos, le.model()->nq);
  VectorD qvel = Eigen::Map<const VectorD>(le.data()->qvel, le.model()->nv);
  edit(qpos, qvel);
  le.set_state(qpos, qvel);
  return le.is_healthy();
}

TEST(LocomotionOptions, HealthyRangesMoveTheHealthLimits) {
  const auto z = [](double v) { return [v](VectorD& q, VectorD&) { q[1] = v; }; };
  const auto angle = [](double v) { return [v](VectorD& q, VectorD&) { q[2] = v; }; };
  EXPECT_TRUE(healthy_at("Hopper-v4", z(0.75)));
  EXPECT_FALSE(healthy_at("Hopper-v4:healthy_z_range=0.8:inf", z(0.75)));
  EXPECT_FALSE(healthy_at("Hopper-v4:healthy_z_range=0.7:1.2", z(1.25)));
  EXPECT_FALSE(healthy_at("Hopper-v4", angle(0.3)));
  EXPECT_TRUE(healthy_at("Hopper-v4:healthy_angle_range=-0.5:0.5", angle(0.3)));
  const auto fast = [](VectorD&, VectorD& v) { v[3] = 8.0; };
  EXPECT_TRUE(healthy_at("Hopper-v4", fast));
  EXPECT_FALSE(healthy_at("Hopper-v4:healthy_state_range=-5:5", fast));
  EXPECT_TRUE(healthy_at("Walker2d-v4", z(0.85)));
  EXPECT_FALSE(healthy_at("Walker2d-v4:healthy_z_range=0.9:2", z(0.85)));
  EXPECT_TRUE(healthy_at("Walker2d-v4:healthy_angle_range=-2:2", angle(1.5)));
  const auto height = [](double v) { return [v](VectorD& q, VectorD&) { q[2] = v; }; };
  EXPECT_TRUE(healthy_at("Ant-v4", height(0.3)));
  EXPECT_FALSE(healthy_at("Ant-v4:healthy_z_range=0.4:1", height(0.3)));
  EXPECT_TRUE(healthy_at("Ant-v4:healthy_z_range=0.3:1", height(0.3)));  // closed
  EXPECT_TRUE(healthy_at("Humanoid-v4", height(1.05)));
  EXPECT_FALSE(healthy_at("Humanoid-v4:healthy_z_range=1.1:2", height(1.05)));
}

TEST(LocomotionOptions, HealthyZRangeMovesTheTerminationStep) {
  // The hopper starts at height 1.25: an upper bound of 1.2 ends the first step.
  auto e = make_env("Hopper-v4:healthy_z_range=0.7:1.2");
  const mjData* d = mujoco(*e).data();
  std::vector<double> obs(11), zero(3, 0.0);
  e->reset(0, obs);
  const double before = d->qpos[0];
  const StepResult r = e->step(zero, obs);
  EXPECT_TRUE(r.terminated);
  // The healthy reward is paid on the terminal step too (v4).
  EXPECT_NEAR(r.reward, (d->qpos[0] - before) / mujoco(*e).dt() + 1.0, 1e-9);
  e = make_env("Hopper-v4");
  e->reset(0, obs);
  EXPECT_FALSE(e->step(zero, obs).terminated);
}

// Without termination the healthy reward is paid only while healthy; the
// test judges health itself from Hopper's definition.
TEST(LocomotionOptions, WithoutTerminationHealthyRewardIsPaidOnlyWhileHealthy) {
  auto e = make_env("Hopper-v4:terminate_when_unhealthy=false,healthy_reward=2");
  MujocoEnv& me = mujoco(*e);
  const mjData* d = me.data();
  std::vector<double> obs(11);
  e->reset(8, obs);
  Rng rng(1);
  int healthy_steps = 0, unhealthy_steps = 0;
  for (int t = 0; t < 300; ++t) {
    const double before = d->qpos[0];
    const StepResult r = e->step(random_action(*e, rng), obs);
    ASSERT_FALSE(r.terminated) << "step " << t;
    bool healthy = d->qpos[1] > 0.7 && std::abs(d->qpos[2]) < 0.2;
    for (int i = 2; i < 6; ++i) healthy = healthy && std::abs(d->qpos[i]) < 100.0;
    for (int i = 0; i < 6; ++i) healthy = healthy && std::abs(d->qvel[i]) < 100.0;
    (healthy ? healthy_steps : unhealthy_steps)++;
    const double expected =
        (d->qpos[0] - before) / me.dt() + (healthy ? 2.0 : 0.0) - 1e-3 * squared(d->ctrl, 3);
    EXPECT_NEAR(r.reward, expected, 1e-9) << "step " << t;
  }
  EXPECT_GT(healthy_steps, 0);
  EXPECT_GT(unhealthy_steps, 0);
}

// --- composites ----------------------------------------------------------------

TEST(LocomotionOptions, CompositesPassTheirOptionsToEveryCopy) {
  auto made = make_env("2x-Hopper-v4:frame_skip=2,xml_file=" + kLongThigh);
  auto& composite = dynamic_cast<CompositeEnv&>(*made);
  EXPECT_EQ(composite.obs_dim(), 22);
  for (int i = 0; i < 2; ++i) {
    auto& copy = dynamic_cast<MujocoEnv&>(composite.copy(i));
    EXPECT_EQ(copy.frame_skip(), 2);
    EXPECT_EQ(copy.model_xml(), kLongThigh);
  }
  auto made_with_args = make_env("2x-Walker2d-v4", {{"healthy_reward", "0.5"}});
  auto& walkers = dynamic_cast<CompositeEnv&>(*made_with_args);
  EXPECT_EQ(dynamic_cast<LocomotionEnv&>(walkers.copy(1)).options().healthy_reward, 0.5);
}

// --- documentation -------------------------------------------------------------

TEST(LocomotionOptions, EachTaskDocumentsTheOptionsItTakes) {
  const std::vector<std::string> all{"xml_file",
                                     "frame_skip",
                                     "forward_reward_weight",
                                     "ctrl_cost_weight",
                                     "contact_cost_weight",
                                     "healthy_reward",
                                     "healthy_z_range",
                                     "healthy_angle_range",
                                     "healthy_state_range",
                                     "reset_noise_scale",
                                     "terminate_when_unhealthy"};
  for (const auto& id : locomotion_ids()) {
    SCOPED_TRACE(id);
    const std::string help = describe_env(id).options;
    for (const auto& key : all) {
      const bool documented = help.find(key + "=") != std::string::npos;
      // Taken exactly when documented: an undocumented option is refused.
      const bool taken =
          env_error(id + ":" + key + "=x").find("unknown option") == std::string::npos;
      EXPECT_EQ(documented, taken) << key;
    }
  }
  const std::string hopper = describe_env("Hopper-v4").options;
  for (const char* text :
       {"frame_skip=<int > 0> simulator steps per step (default 4)", "(default 0.001)",
        "healthy_z_range=<lo:hi> healthy torso height (default 0.7:inf)", "(default -0.2:0.2)",
        "(default -100:100)", "(default 0.005)", "xml_file=<path> MJCF model (default hopper.xml"})
    EXPECT_NE(hopper.find(text), std::string::npos) << text << "\n" << hopper;
  EXPECT_NE(describe_env("Humanoid-v4")
                .options.find("forward_reward_weight=<number> weight of "
                              "the forward velocity (default 1.25)"),
            std::string::npos);
}

// --- bad input -----------------------------------------------------------------

TEST(LocomotionOptions, UnknownOptionsListTheAcceptedOnes) {
  EXPECT_EQ(env_error("Hopper-v4:noise=3"),
            "Hopper-v4: unknown option 'noise' (accepted: xml_file, frame_skip, "
            "forward_reward_weight, ctrl_cost_weight, healthy_reward, healthy_z_range, "
            "healthy_angle_range, healthy_state_range, reset_noise_scale, "
            "terminate_when_unhealthy)");
  EXPECT_EQ(env_error("HalfCheetah-v4:healthy_reward=1"),
            "HalfCheetah-v4: unknown option 'healthy_reward' (accepted: xml_file, frame_skip, "
            "forward_reward_weight, ctrl_cost_weight, reset_noise_scale)");
  EXPECT_NE(env_error("Walker2d-v4:healthy_state_range=-1:1").find("unknown option"),
            std::string::npos);
  EXPECT_NE(env_error("Hopper-v4:contact_cost_weight=1").find("unknown option"), std::string::npos);
  EXPECT_NE(error_of([] {
              make_env("Ant-v4", {{"use_contact_forces", "true"}});
            }).find("Ant-v4: unknown option 'use_contact_forces' (accepted: xml_file, "),
            std::string::npos);
}

TEST(LocomotionOptions, BadValuesNameTheOptionAndTheValue) {
  const std::vector<std::pair<std::string, std::string>> cases{
      {"frame_skip=0", "frame_skip must be a positive integer, got '0'"},
      {"frame_skip=2.5", "frame_skip must be a positive integer, got '2.5'"},
      {"frame_skip=", "frame_skip must be a positive integer, got ''"},
      {"frame_skip=99999999999", "frame_skip must be a positive integer, got '99999999999'"},
      {"ctrl_cost_weight=abc", "ctrl_cost_weight must be a finite number >= 0, got 'abc'"},
      {"ctrl_cost_weight=-1", "ctrl_cost_weight must be a finite number >= 0, got '-1'"},
      {"forward_reward_weight=nan", "forward_reward_weight must be a finite number, got 'nan'"},
      {"healthy_reward=inf", "healthy_reward must be a finite number, got 'inf'"},
      {"reset_noise_scale=-0.1", "reset_noise_scale must be a finite number >= 0, got '-0.1'"},
      {"healthy_z_range=0.7",
       "healthy_z_range must be two numbers lo:hi with lo < hi (e.g. "
       "0.7:inf), got '0.7'"},
      {"healthy_z_range=1:0.5",
       "healthy_z_range must be two numbers lo:hi with lo < hi (e.g. "
       "0.7:inf), got '1:0.5'"},
      {"healthy_angle_range=a:b",
       "healthy_angle_range must be two numbers lo:hi with lo < hi "
       "(e.g. 0.7:inf), got 'a:b'"},
      {"healthy_state_range=-1:1:2",
       "healthy_state_range must be two numbers lo:hi with lo < hi "
       "(e.g. 0.7:inf), got '-1:1:2'"},
      {"terminate_when_unhealthy=yes", "terminate_when_unhealthy must be true or false, got 'yes'"},
      {"xml_file=", "xml_file must be a file path, got ''"},
  };
  for (const auto& [option, message] : cases)
    EXPECT_EQ(env_error("Hopper-v4:" + option), "Hopper-v4: " + message);
  EXPECT_EQ(env_error("Ant-v4:contact_cost_weight=-2"),
            "Ant-v4: contact_cost_weight must be a finite number >= 0, got '-2'");
}

TEST(LocomotionOptions, MissingModelFilesAreErrors) {
  EXPECT_EQ(env_error("Hopper-v4:xml_file=no_such_model.xml"),
            "Hopper-v4: model file 'no_such_model.xml' not found in the working directory or in " +
                model_dir());
  EXPECT_EQ(env_error("Walker2d-v4:xml_file=no/such.xml"),
            "Walker2d-v4: model file 'no/such.xml' not found in the working directory");
  EXPECT_EQ(env_error("Ant-v4:xml_file=/no/such.xml"),
            "Ant-v4: model file '/no/such.xml' not found");
  const std::string junk = (scratch() / "junk.xml").string();
  std::ofstream(junk) << "not a model";
  const std::string unreadable = env_error("Hopper-v4:xml_file=" + junk);
  EXPECT_EQ(unreadable.find("cannot load MuJoCo model " + junk + ": "), 0u) << unreadable;
  EXPECT_EQ(unreadable.find('\n'), std::string::npos) << unreadable;  // MuJoCo's, on one line
}

TEST(LocomotionOptions, ModelsLackingWhatTheTaskReadsAreErrors) {
  const std::string no_rooty =
      edited_model("hopper.xml", "name=\"rooty\"", "name=\"pitch\"", "no_rooty.xml");
  EXPECT_EQ(env_error("Hopper-v4:xml_file=" + no_rooty),
            "Hopper-v4: model " + no_rooty + " has no joint named 'rooty'");
  const std::string hinged =
      edited_model("walker2d.xml", "name=\"rootz\" class=\"root\" type=\"slide\"",
                   "name=\"rootz\" class=\"root\" type=\"hinge\"", "hinged_rootz.xml");
  EXPECT_EQ(env_error("Walker2d-v4:xml_file=" + hinged),
            "Walker2d-v4: model " + hinged + ": joint 'rootz' must be a slide joint");
  const std::string no_torso =
      edited_model("ant.xml", "body name=\"torso\"", "body name=\"core\"", "no_torso.xml");
  EXPECT_EQ(env_error("Ant-v4:xml_file=" + no_torso),
            "Ant-v4: model " + no_torso + " has no body named 'torso'");
  const std::string hopper = model_dir() + "/hopper.xml";
  EXPECT_EQ(env_error("Humanoid-v4:xml_file=" + hopper),
            "Humanoid-v4: model " + hopper + ": body 'torso' must have a free joint");
  EXPECT_EQ(env_error("HalfCheetah-v4:xml_file=ant.xml"),
            "HalfCheetah-v4: model " + model_dir() + "/ant.xml has no joint named 'rootx'");
}

// --- a user's model ------------------------------------------------------------

// Works in `dir` for its lifetime.
struct WorkingDirectory {
  explicit WorkingDirectory(const fs::path& dir) : previous(fs::current_path()) {
    fs::current_path(dir);
  }
  ~WorkingDirectory() { fs::current_path(previous); }
  WorkingDirectory(const WorkingDirectory&) = delete;
  WorkingDirectory& operator=(const WorkingDirectory&) = delete;
  fs::path previous;
};

TEST(LocomotionOptions, ModelFilesAreFoundAsDocumented) {
  const fs::path dir = scratch() / "lookup";
  fs::create_directories(dir / "sub");
  fs::copy_file(kLongThigh, dir / "sub" / "long.xml", fs::copy_options::overwrite_existing);
  fs::copy_file(kLongThigh, dir / "hopper.xml", fs::copy_options::overwrite_existing);
  std::unique_ptr<Env> relative, dotted, bare_here, bare_models;
  {
    const WorkingDirectory in(dir);
    relative = make_env("Hopper-v4:xml_file=sub/long.xml");
    dotted = make_env("Hopper-v4:xml_file=./sub/../sub/long.xml");
    bare_here = make_env("Hopper-v4:xml_file=hopper.xml");  // the working directory's first
    bare_models = make_env("Walker2d-v4:xml_file=walker2d.xml");
  }
  EXPECT_EQ(relative->model_xml(), (dir / "sub" / "long.xml").string());
  EXPECT_EQ(dotted->model_xml(), relative->model_xml());
  EXPECT_EQ(mujoco(*dotted).model(), mujoco(*relative).model());  // loaded once
  EXPECT_EQ(bare_here->model_xml(), (dir / "hopper.xml").string());
  EXPECT_EQ(bare_models->model_xml(), model_dir() + "/walker2d.xml");
  EXPECT_EQ(make_env("Hopper-v4:xml_file=" + kLongThigh)->model_xml(), kLongThigh);
}

TEST(LocomotionOptions, RootJointsAreFoundByName) {
  // The root joints in another order: rootx is qpos[2], rootz qpos[0].
  const std::string from =
      "<joint name=\"rootx\" class=\"root\" type=\"slide\" axis=\"1 0 0\" pos=\"0 0 -1.25\"/>\n"
      "      <joint name=\"rootz\" class=\"root\" type=\"slide\" axis=\"0 0 1\" pos=\"0 0 -1.25\" "
      "ref=\"1.25\"/>\n"
      "      <joint name=\"rooty\" class=\"root\" type=\"hinge\" axis=\"0 1 0\" pos=\"0 0 0\"/>";
  const std::string to =
      "<joint name=\"rootz\" class=\"root\" type=\"slide\" axis=\"0 0 1\" pos=\"0 0 -1.25\" "
      "ref=\"1.25\"/>\n"
      "      <joint name=\"rooty\" class=\"root\" type=\"hinge\" axis=\"0 1 0\" pos=\"0 0 0\"/>\n"
      "      <joint name=\"rootx\" class=\"root\" type=\"slide\" axis=\"1 0 0\" pos=\"0 0 "
      "-1.25\"/>";
  const std::string path = edited_model("hopper.xml", from, to, "reordered.xml");
  auto e = make_env("Hopper-v4:reset_noise_scale=0,xml_file=" + path);
  MujocoEnv& me = mujoco(*e);
  const mjData* d = me.data();
  std::vector<double> obs(11);
  e->reset(0, obs);
  EXPECT_EQ(obs[0], 1.25);  // z, then the angle: x is left out
  Rng rng(4);
  for (int t = 0; t < 10; ++t) {
    const double before = d->qpos[2];
    const StepResult r = e->step(random_action(*e, rng), obs);
    for (int i = 0; i < 2; ++i) EXPECT_EQ(obs[static_cast<size_t>(i)], d->qpos[i]);
    for (int i = 3; i < 6; ++i) EXPECT_EQ(obs[static_cast<size_t>(i - 1)], d->qpos[i]);
    const double expected = (d->qpos[2] - before) / me.dt() + 1.0 - 1e-3 * squared(d->ctrl, 3);
    EXPECT_NEAR(r.reward, expected, 1e-9);
    if (r.terminated) break;
  }
}

TEST(LocomotionOptions, ObservationSizesFollowTheModel) {
  // A foot with a second (unactuated) hinge: nq = nv = 7.
  const std::string path =
      edited_model("hopper.xml", "<geom name=\"foot_geom\"",
                   "<joint name=\"foot_roll\" type=\"hinge\" axis=\"1 0 0\" pos=\"-0.13 0 0.1\" "
                   "range=\"-10 10\"/>\n            <geom name=\"foot_geom\"",
                   "two_foot_joints.xml");
  auto e = make_env("Hopper-v4:xml_file=" + path);
  EXPECT_EQ(mujoco(*e).model()->nq, 7);
  EXPECT_EQ(e->obs_dim(), 13);
  EXPECT_EQ(e->act_dim(), 3);
  std::vector<double> obs(13);
  e->reset(1, obs);
  EXPECT_FALSE(e->step(std::vector<double>(3, 0.1), obs).terminated);
}

TEST(LocomotionOptions, LongThighHopperHasTheSameSizesAndOtherDynamics) {
  auto plain = make_env("Hopper-v4");
  auto e = make_env("Hopper-v4:xml_file=" + kLongThigh);
  EXPECT_EQ(e->id(), "Hopper-v4");
  EXPECT_EQ(e->model_xml(), kLongThigh);
  EXPECT_EQ(e->obs_dim(), plain->obs_dim());
  EXPECT_EQ(e->act_dim(), plain->act_dim());
  const mjModel* m = mujoco(*e).model();
  const mjModel* p = mujoco(*plain).model();
  EXPECT_EQ(m->nq, p->nq);
  EXPECT_EQ(m->nv, p->nv);
  EXPECT_GT(m->body_mass[2], p->body_mass[2]);  // the thigh
  EXPECT_EQ(m->qpos0[1], 1.35);
  // Same seed, same actions: other states.
  std::vector<double> a(11), b(11);
  plain->reset(5, a);
  e->reset(5, b);
  Rng rng(6);
  double apart = 0.0;
  for (int t = 0; t < 20; ++t) {
    const std::vector<double> act = random_action(*e, rng);
    plain->step(act, a);
    e->step(act, b);
    for (int i = 1; i < 11; ++i)
      apart = std::max(apart, std::abs(a[static_cast<size_t>(i)] - b[static_cast<size_t>(i)]));
  }
  EXPECT_GT(apart, 0.05);
}

TEST(LocomotionOptions, LongThighHopperTrainsThroughTheLibrary) {
  algo::RunSpec spec = testing::small_spec("Hopper-v4", "ppo", 2);
  spec.env_arg = {"xml_file=" + kLongThigh, "frame_skip=3"};
  spec.threads = 2;
  algo::Trainer trainer(spec);
  int iterations = 0;
  while (!trainer.done()) {
    const algo::IterationStats s = trainer.iterate();
    ++iterations;
    EXPECT_TRUE(std::isfinite(s.episode_return_mean));
    EXPECT_TRUE(std::isfinite(s.policy_loss));
    EXPECT_TRUE(std::isfinite(s.value_loss));
    EXPECT_GT(s.episodes, 0);
  }
  EXPECT_EQ(iterations, 2);
}

TEST(LocomotionOptions, LongThighHopperTrainsThroughTheCommandLine) {
  const fs::path out = testing::fresh_dir("long-thigh");
  const auto r = testing::run_cli(
      "train --env Hopper-v4 --env-arg xml_file=" + testing::shell_quote(kLongThigh) +
      " --env-arg healthy_z_range=0.6:inf --envs 2 --threads 2 --steps-per-iteration 256 "
      "--minibatches 4 --epochs 2 --steps 512 --seed 2 --quiet --out " +
      out.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream in(out / "progress.csv");
  std::vector<std::string> rows;
  for (std::string line; std::getline(in, line);) rows.push_back(line);
  ASSERT_EQ(rows.size(), 3u);  // header and 2 iterations
  for (size_t i = 1; i < rows.size(); ++i) {
    std::stringstream fields(rows[i].substr(0, rows[i].find('"')));
    int numbers = 0;
    for (std::string f; std::getline(fields, f, ',');) {
      if (f.empty()) continue;  // columns of presets with a critic
      EXPECT_TRUE(std::isfinite(std::stod(f))) << rows[i];
      ++numbers;
    }
    EXPECT_GT(numbers, 10) << rows[i];
  }
  const std::string config = read_text((out / "config.json").string());
  EXPECT_NE(config.find("xml_file=" + kLongThigh), std::string::npos) << config;
  fs::remove_all(out);
}

}  // namespace
}  // namespace posa::env
