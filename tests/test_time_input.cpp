// The time-remaining input (RunSpec::time_input): the value network and
// the critic read tau = (T - t) / T beside the observation, the end of a
// truncated episode is terminal, and runs with it are reproducible,
// resume, refuse tasks without an episode limit and checkpoints of the
// other setting, and can be decomposed (algo/variance_decomposition.hpp).

#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "error_matchers.hpp"
#include "posa/algo/stages.hpp"
#include "posa/algo/task.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/algo/variance_decomposition.hpp"
#include "posa/core/error.hpp"
#include "posa/io/bytes.hpp"
#include "posa/io/checkpoint.hpp"
#include "run_signature.hpp"
#include "small_spec.hpp"

namespace posa::algo {
namespace {

using testing::expect_continues;
using testing::resumed_after;
using testing::run_to_end;

// The quadratic task never terminates, so its episodes end at the limit
// only: at step t of a rollout from a reset, env e has t mod 5 steps behind it.
constexpr int kLimit = 5;
const char* const kShort = "Quadratic-m4-k2:horizon=5";

// One rollout of the stages themselves, to read the buffer the trainer keeps.
struct Rollout {
  RunSpec spec;
  env::VecEnv envs;
  TrainState state;
  RolloutBuffer buffer;
  dist::StatsSync obs_sync, return_sync;
  Workers workers;

  explicit Rollout(RunSpec s)
      : spec(std::move(s)),
        envs(task_factory(spec), spec.envs, spec.threads, spec.seed),
        state(initial_state(spec, estimator(), envs.obs_dim(), envs.act_dim(),
                            Partition::single_block(static_cast<int>(envs.act_dim())), 0)),
        buffer(make_rollout_buffer(spec, envs.obs_dim(), envs.act_dim(), 1)),
        obs_sync(envs.obs_dim()),
        return_sync(1),
        workers{envs, dist::single_process(), obs_sync, return_sync} {
    PhaseTimes times;
    collect(spec, state, buffer, workers, times);
  }
  [[nodiscard]] estimator::EstimatorSpec estimator() const {
    return estimator::resolve_estimator(spec.estimator, spec.subspaces, spec.baseline,
                                        spec.covariance, static_cast<int>(envs.act_dim()));
  }
  // V of one observation with tau, computed here from the network alone.
  [[nodiscard]] double value(const Matrix& obs, Scalar tau) const {
    Matrix in(obs.rows() + 1, 1);
    in.topRows(obs.rows()) = obs;
    in(obs.rows(), 0) = tau;
    nn::Mlp::Cache cache;
    return state.value.net.forward(state.value.params.data(), in, cache)(0, 0);
  }
};

RunSpec short_spec(bool time_input) {
  // 12 steps per environment: two truncations each, and a rollout that
  // ends mid-episode.
  RunSpec s = testing::small_spec(kShort, "ppo", 1, 24);
  s.time_input = time_input;
  s.gamma = 0.9;
  s.gae_lambda = 0.8;
  s.threads = 1;
  s.seed = 4;
  s.critic_minibatches = 4;
  s.validate();
  return s;
}

double expected_tau(Index t) {
  return static_cast<double>(kLimit - t % kLimit) / kLimit;
}

TEST(TimeInput, ValueNetworkReadsTheTimeLeftAndThePolicyDoesNot) {
  const Rollout r(short_spec(true));
  const RolloutBuffer& b = r.buffer;
  const Index n = r.spec.envs, d = r.envs.obs_dim();
  ASSERT_EQ(r.state.value.net.input_size(), d + 1);
  EXPECT_EQ(r.state.policy.obs_dim(), d);
  ASSERT_EQ(b.tau.rows(), 1);
  ASSERT_EQ(b.value_obs.rows(), d + 1);
  for (Index t = 0; t < r.spec.steps_per_env(); ++t)
    for (Index e = 0; e < n; ++e) {
      const Index i = t * n + e;
      EXPECT_FLOAT_EQ(b.tau(0, i), static_cast<Scalar>(expected_tau(t))) << "step " << t;
      EXPECT_TRUE(b.value_obs.col(i).head(d) == b.obs.col(i)) << "step " << t;
      EXPECT_EQ(b.value_obs(d, i), b.tau(0, i));
      EXPECT_NEAR(b.values(e, t), r.value(b.obs.col(i), static_cast<Scalar>(expected_tau(t))), 1e-5)
          << "step " << t;
      EXPECT_EQ(b.truncated(e, t) != 0, t % kLimit == kLimit - 1) << "step " << t;
      EXPECT_EQ(b.terminated(e, t), 0);
    }
  // After the last step (12): 2 steps into the third episode.
  for (Index e = 0; e < n; ++e)
    EXPECT_NEAR(b.last_values[e], r.value(r.state.obs.col(e), Scalar(3) / kLimit), 1e-5);
}

TEST(TimeInput, TruncationIsTerminal) {
  Rollout r(short_spec(true));
  RolloutBuffer& b = r.buffer;
  compute_advantages(r.spec, b, dist::single_process());
  const double gamma = *r.spec.gamma, lambda = r.spec.gae_lambda;
  const Index steps = r.spec.steps_per_env();
  for (Index e = 0; e < r.spec.envs; ++e) {
    // GAE by hand, where the limit ends the task: nothing after it.
    double next_adv = 0.0;
    for (Index t = steps - 1; t >= 0; --t) {
      const bool end = t % kLimit == kLimit - 1;
      const double next_v = end ? 0.0 : (t + 1 < steps ? b.values(e, t + 1) : b.last_values[e]);
      const double delta = b.rewards(e, t) + gamma * next_v - b.values(e, t);
      next_adv = delta + (end ? 0.0 : gamma * lambda * next_adv);
      EXPECT_NEAR(b.advantages(e, t), next_adv, 1e-9) << "step " << t;
      if (end) {
        EXPECT_EQ(b.final_values(e, t), 0.0);
      }
    }
  }
  // Without the time input the truncation bootstraps from V(final obs).
  const Rollout plain(short_spec(false));
  EXPECT_EQ(plain.buffer.value_obs.size(), 0);
  EXPECT_EQ(plain.state.value.net.input_size(), plain.envs.obs_dim());
  EXPECT_NE(plain.buffer.final_values(0, kLimit - 1), 0.0);
}

RunSpec run_spec(const std::string& env, const std::string& estimator, int iterations) {
  RunSpec c = testing::small_spec(env, estimator, iterations);
  c.time_input = true;
  c.threads = 2;
  c.seed = 7;
  c.partition_warmup = 1;
  c.partition_patience = 1;
  return c;
}

struct Case {
  const char* env;
  const char* estimator;
  const char* units;  // critic_action_units
};

class TimeInputRun : public ::testing::TestWithParam<Case> {};

TEST_P(TimeInputRun, IsReproducibleAndResumesToTheUninterruptedRun) {
  RunSpec c = run_spec(GetParam().env, GetParam().estimator, 6);
  set_setting(c, "critic_action_units", GetParam().units);
  Trainer straight(c);
  const auto rows = run_to_end(straight);

  RunSpec one_thread = c;
  one_thread.threads = 1;
  Trainer again(one_thread);
  expect_continues(again, rows, 0);
  EXPECT_TRUE(again.value_params() == straight.value_params());

  auto resumed = resumed_after(c, 3);
  EXPECT_TRUE(resumed->spec().time_input);
  expect_continues(*resumed, rows, 3);
  EXPECT_TRUE(resumed->policy().params() == straight.policy().params());
  EXPECT_TRUE(resumed->value_params() == straight.value_params());
  EXPECT_TRUE(resumed->critic_params() == straight.critic_params());
  EXPECT_TRUE(resumed->done());
}

INSTANTIATE_TEST_SUITE_P(TimeInput, TimeInputRun,
                         ::testing::Values(Case{"Quadratic-m6-k2:horizon=20", "asdg", "policy"},
                                           Case{"Hopper-v4", "gadb", "raw"}),
                         [](const auto& info) { return std::string(info.param.estimator); });

TEST(TimeInput, TimeInputChangesTheRun) {
  RunSpec with = run_spec(kShort, "asdg", 2), without = with;
  without.time_input = false;
  Trainer a(with), b(without);
  EXPECT_EQ(a.value_params().size(), b.value_params().size() + 64);  // one more input to 64 units
  EXPECT_GT(a.critic_params().size(), b.critic_params().size());
  EXPECT_EQ(a.policy().params().size(), b.policy().params().size());
  EXPECT_NE(a.iterate().value_loss, b.iterate().value_loss);
}

// A task that never ends its episodes.
class EndlessEnv final : public env::Env {
 public:
  [[nodiscard]] std::string id() const override { return "Endless-v0"; }
  [[nodiscard]] Index obs_dim() const override { return 1; }
  [[nodiscard]] Index act_dim() const override { return 1; }
  [[nodiscard]] const VectorD& action_low() const override { return low_; }
  [[nodiscard]] const VectorD& action_high() const override { return high_; }
  [[nodiscard]] int horizon() const override { return 0; }
  void reset(std::uint64_t, std::span<double> obs) override {
    steps_ = 0;
    obs[0] = 0.0;
  }
  env::StepResult step(std::span<const double>, std::span<double> obs) override {
    ++steps_;
    obs[0] = 0.0;
    return {};
  }
  [[nodiscard]] int elapsed_steps() const override { return steps_; }

 private:
  VectorD low_ = VectorD::Constant(1, -1.0), high_ = VectorD::Constant(1, 1.0);
  int steps_ = 0;
};

TEST(TimeInput, TaskWithoutAnEpisodeLimitIsRefused) {
  RunSpec c = run_spec("Endless-v0", "ppo", 1);
  const auto endless = [] { return std::make_unique<EndlessEnv>(); };
  const std::string msg = testing::error_message([&] { Trainer t(c, endless); });
  EXPECT_NE(msg.find("time_input"), std::string::npos) << msg;
  EXPECT_NE(msg.find("Endless-v0"), std::string::npos) << msg;
  EXPECT_NE(msg.find("episode limit"), std::string::npos) << msg;
  EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
  c.time_input = false;
  EXPECT_NO_THROW(Trainer(c, endless));
}

TEST(TimeInput, CheckpointOfTheOtherSettingIsRefused) {
  Trainer timed(run_spec(kShort, "asdg", 2));
  timed.iterate();
  const io::Checkpoint ck = timed.checkpoint();
  // A resume may not switch it.
  testing::expect_error(
      [&] {
        Trainer::from_checkpoint(ck, nullptr, nullptr, [](RunSpec& s) { s.time_input = false; });
      },
      {"time_input differs from the run's config"});
  // A checkpoint whose configuration says otherwise than its networks.
  for (const bool flag : {false, true}) {
    RunSpec c = run_spec(kShort, "asdg", 2);
    c.time_input = flag;
    Trainer t(c);
    t.iterate();
    io::Checkpoint other = t.checkpoint();
    const auto& text = other.get("config");
    nlohmann::json cfg = nlohmann::json::parse(std::string(text.begin(), text.end()));
    cfg["time_input"] = !flag;
    const std::string edited = cfg.dump();
    other.set("config", {edited.begin(), edited.end()});
    testing::expect_error(
        [&] { Trainer::from_checkpoint(other); },
        {"checkpoint section 'value'", std::string("time_input is ") + (flag ? "false" : "true")});
  }
}

TEST(TimeInput, VarianceDecompositionOfARunWithIt) {
  // Episodes of 5 steps and gamma 0.9: the continuations cross the limit.
  RunSpec spec = run_spec(kShort, "asdg", 1);
  spec.gamma = 0.9;
  Trainer trainer(spec);
  trainer.iterate();
  const auto subject = checkpoint_subject(trainer.checkpoint(), "a time_input run");
  EXPECT_TRUE(subject.trainer->spec().time_input);
  DecompositionConfig c;
  c.estimators = {estimator::Preset::kPpo, estimator::Preset::kAsdg, estimator::Preset::kGadb};
  c.states = 8;
  c.actions = 2;
  c.continuations = 2;
  c.bootstrap = 20;
  c.reference_steps = 256;
  c.threads = 2;
  c.seed = 3;
  const DecompositionReport r = decompose_variance(subject, c);
  EXPECT_EQ(r.critic, "run");
  EXPECT_GT(r.horizon, kLimit);
  for (const auto& e : r.estimators) {
    EXPECT_TRUE(std::isfinite(e.total.value)) << e.name;
    EXPECT_TRUE(std::isfinite(e.action.value)) << e.name;
    EXPECT_EQ(e.trajectory.value, r.estimators[0].trajectory.value) << e.name;
  }
  // The same measurement again: the same numbers.
  const DecompositionReport again = decompose_variance(subject, c);
  EXPECT_EQ(again.estimators[1].total.value, r.estimators[1].total.value);

  // A fresh policy with the time input: the critic is fitted on [s; tau].
  RunSpec fresh = spec;
  fresh.estimator = estimator::Preset::kGadb;
  const DecompositionReport f = decompose_variance(fresh_subject(fresh), c);
  EXPECT_EQ(f.critic, "fitted");
  for (const auto& e : f.estimators) EXPECT_TRUE(std::isfinite(e.total.value)) << e.name;
}

}  // namespace
}  // namespace posa::algo
