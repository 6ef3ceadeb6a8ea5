// The environment registry is public: a user's task registered with
// register_env is made, listed and trained like posa's own, and a trainer
// takes any environment factory, registered or not.

#include <gtest/gtest.h>

#include <algorithm>

#include "error_matchers.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/core/rng.hpp"
#include "posa/env/registry.hpp"
#include "posa/io/bytes.hpp"
#include "posa/io/checkpoint.hpp"
#include "small_spec.hpp"

namespace posa::env {
namespace {

// A task posa does not ship: reach a target drawn at every step; reward
// -|a - target|^2 / 2, an episode of `horizon` steps.
class ReachEnv final : public Env {
 public:
  explicit ReachEnv(int horizon = 20) : horizon_(horizon), low_(2), high_(2) {
    low_.setConstant(-3.0);
    high_.setConstant(3.0);
  }
  [[nodiscard]] std::string id() const override { return "Reach-v0"; }
  [[nodiscard]] Index obs_dim() const override { return 2; }
  [[nodiscard]] Index act_dim() const override { return 2; }
  [[nodiscard]] const VectorD& action_low() const override { return low_; }
  [[nodiscard]] const VectorD& action_high() const override { return high_; }
  [[nodiscard]] int horizon() const override { return horizon_; }
  void reset(std::uint64_t seed, std::span<double> obs) override {
    rng_ = Rng(seed, 7);
    elapsed_ = 0;
    draw(obs);
  }
  StepResult step(std::span<const double> action, std::span<double> obs) override {
    double a[2];
    validate_and_clip(*this, action, a);
    const double d0 = a[0] - target_[0], d1 = a[1] - target_[1];
    ++elapsed_;
    draw(obs);
    return {-0.5 * (d0 * d0 + d1 * d1), false, elapsed_ >= horizon_};
  }
  [[nodiscard]] int elapsed_steps() const override { return elapsed_; }
  void save_state(io::ByteWriter& out) const override {
    io::put_rng(out, rng_);
    out.put<std::int32_t>(elapsed_);
    out.put<double>(target_[0]);
    out.put<double>(target_[1]);
  }
  void load_state(io::ByteReader& in) override {
    io::get_rng(in, rng_);
    elapsed_ = in.get<std::int32_t>();
    target_[0] = in.get<double>();
    target_[1] = in.get<double>();
  }

 private:
  void draw(std::span<double> obs) {
    target_[0] = obs[0] = rng_.normal();
    target_[1] = obs[1] = rng_.normal();
  }
  int horizon_;
  VectorD low_, high_;
  Rng rng_{0, 0};
  int elapsed_ = 0;
  double target_[2] = {0, 0};
};

void register_reach_once() {
  static const bool done = [] {
    register_env(
        "Reach-v0", "reach a target drawn at every step (a test task)",
        [](const EnvArgs& args) {
          int horizon = 20;
          for (const auto& [k, v] : args) {
            POSA_REQUIRE(k == "horizon", "Reach-v0 has no option '" + k + "'");
            horizon = std::stoi(v);
          }
          return std::make_unique<ReachEnv>(horizon);
        },
        "horizon=<steps>");
    return true;
  }();
  (void)done;
}

TEST(Registry, AUsersTaskIsMadeAndListedLikePosasOwn) {
  register_reach_once();
  EXPECT_TRUE(is_registered("Reach-v0"));
  EXPECT_TRUE(is_registered("Reach-v0:horizon=5"));
  EXPECT_FALSE(is_registered("Reach-v1"));
  EXPECT_EQ(make_env("Reach-v0:horizon=5")->horizon(), 5);
  EXPECT_EQ(make_env("Reach-v0", {{"horizon", "7"}})->horizon(), 7);
  testing::expect_error([] { (void)make_env("Reach-v0:speed=2"); }, {"no option 'speed'"});
  const auto ids = list_envs();
  const auto it =
      std::find_if(ids.begin(), ids.end(), [](const EnvInfo& i) { return i.id == "Reach-v0"; });
  ASSERT_NE(it, ids.end());
  EXPECT_EQ(it->options, "horizon=<steps>");
  EXPECT_EQ(ids.front().id, "Hopper-v4");  // posa's own first
  // Composites of it come with the registry's families.
  EXPECT_EQ(make_env("3x-Reach-v0")->act_dim(), 6);
  testing::expect_error([] { (void)make_env("Nope-v0"); },
                        {"unknown environment 'Nope-v0'", "Reach-v0", "Quadratic-m<M>-k<K>"});
}

TEST(Registry, AnIdRegisteredTwiceIsAnError) {
  register_reach_once();
  const auto make = [](const EnvArgs&) { return std::make_unique<ReachEnv>(); };
  testing::expect_error([&] { register_env("Reach-v0", "again", make); },
                        {"'Reach-v0' is already registered"});
  testing::expect_error([&] { register_env("Hopper-v4", "mine", make); },
                        {"'Hopper-v4' is already registered"});
  testing::expect_error([&] { register_env("Quadratic-m3-k1", "mine", make); },
                        {"already registered (Quadratic-m<M>-k<K>)"});
  testing::expect_error([&] { register_env("Bad:id", "mine", make); }, {"may not hold"});
}

algo::RunSpec reach_spec() {
  return testing::small_spec("Reach-v0", "adfb", 4);
}

// By id through the registry, or by a factory the registry never saw: the
// same run; a checkpoint of it resumes with the factory.
TEST(Registry, TheTrainerTakesAnIdOrAFactory) {
  register_reach_once();
  algo::Trainer by_id(reach_spec());
  algo::RunSpec unregistered = reach_spec();
  unregistered.env = "my-reach";  // only a name now
  algo::Trainer by_factory(unregistered, [] { return std::make_unique<ReachEnv>(); });
  for (int i = 0; i < 2; ++i) {
    const auto a = by_id.iterate(), b = by_factory.iterate();
    EXPECT_EQ(a.policy_loss, b.policy_loss);
    EXPECT_EQ(a.episode_return_mean, b.episode_return_mean);
  }
  EXPECT_EQ(by_id.policy().params(), by_factory.policy().params());
  const io::Checkpoint ck = by_factory.checkpoint();
  auto resumed =
      algo::Trainer::from_checkpoint(ck, nullptr, [] { return std::make_unique<ReachEnv>(); });
  EXPECT_EQ(resumed->iterate().policy_loss, by_id.iterate().policy_loss);
  EXPECT_THROW((void)algo::Trainer::from_checkpoint(ck), Error);  // "my-reach" is no id
}

}  // namespace
}  // namespace posa::env
