#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <mutex>
#include <set>
#include <thread>

#include "posa/core/error.hpp"
#include "posa/core/thread_pool.hpp"
#include "posa/env/vec_env.hpp"

namespace posa::env {
namespace {

TEST(ThreadPool, RunsEveryTaskOnceAndRethrows) {
  for (int threads : {1, 2, 3}) {
    ThreadPool pool(threads);
    for (int round = 0; round < 50; ++round) {
      std::vector<int> hits(37, 0);
      pool.run(37, [&](int i) { ++hits[static_cast<size_t>(i)]; });
      for (int h : hits) ASSERT_EQ(h, 1);
    }
    EXPECT_THROW(pool.run(5,
                          [](int i) {
                            if (i == 3) throw Error("task 3 failed");
                          }),
                 Error);
    std::atomic<int> count{0};
    pool.run(4, [&](int) { ++count; });  // still usable after an exception
    EXPECT_EQ(count.load(), 4);
  }
  EXPECT_THROW(ThreadPool(0), Error);
}

// Edge sizes for the two-thread front/back claiming, and both threads at
// work when tasks take long enough to share.
TEST(ThreadPool, EmptyAndSingleJobsAndBothThreadsWork) {
  ThreadPool pool(2);
  int calls = 0;
  pool.run(0, [&](int) { ++calls; });
  EXPECT_EQ(calls, 0);
  pool.run(1, [&](int i) { calls += 1 + i; });
  EXPECT_EQ(calls, 1);
  std::mutex mutex;
  std::set<std::thread::id> ids;
  std::vector<int> hits(8, 0);
  pool.run(8, [&](int i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(3));
    std::lock_guard<std::mutex> lock(mutex);
    ids.insert(std::this_thread::get_id());
    ++hits[static_cast<size_t>(i)];
  });
  for (int h : hits) EXPECT_EQ(h, 1);
  EXPECT_EQ(ids.size(), 2u);
}

// A rollout of `steps` steps with actions from a fixed stream, recorded in full.
struct Trace {
  std::vector<double> obs, rewards, final_obs;
  std::vector<int> dones;
  std::vector<double> episode_returns;
  bool operator==(const Trace&) const = default;
};

Trace rollout(const std::string& id, int num_envs, int threads, std::uint64_t seed, int steps) {
  VecEnv venv(env_factory(id), num_envs, threads, seed);
  venv.reset();
  Trace t;
  Rng rng(99);
  Matrix actions(venv.act_dim(), num_envs);
  for (int s = 0; s < steps; ++s) {
    for (Index c = 0; c < actions.cols(); ++c)
      for (Index r = 0; r < actions.rows(); ++r)
        actions(r, c) = static_cast<Scalar>(rng.uniform(-1, 1));
    venv.step(actions);
    t.obs.insert(t.obs.end(), venv.obs().data(), venv.obs().data() + venv.obs().size());
    t.rewards.insert(t.rewards.end(), venv.rewards().data(), venv.rewards().data() + num_envs);
    for (int i = 0; i < num_envs; ++i) {
      const int done =
          venv.terminated()[static_cast<size_t>(i)] * 2 + venv.truncated()[static_cast<size_t>(i)];
      t.dones.push_back(done);
      if (done) {
        auto col = venv.final_obs().col(i);
        t.final_obs.insert(t.final_obs.end(), col.data(), col.data() + col.size());
      }
    }
    for (const auto& ep : venv.finished()) t.episode_returns.push_back(ep.episode_return);
  }
  return t;
}

TEST(VecEnv, ResultsDoNotDependOnTheThreadCount) {
  const Trace one = rollout("Hopper-v4", 5, 1, 3, 150);
  const Trace two = rollout("Hopper-v4", 5, 2, 3, 150);
  const Trace three = rollout("Hopper-v4", 5, 3, 3, 150);
  EXPECT_FALSE(
      one.episode_returns.empty());  // random actions topple the hopper: auto-reset was exercised
  EXPECT_TRUE(one == two);
  EXPECT_TRUE(one == three);
  EXPECT_FALSE(one == rollout("Hopper-v4", 5, 2, 4, 150));
}

TEST(VecEnv, AutoResetKeepsTheFinalObservationAndMatchesSingleEnvironments) {
  // Horizon 7: every episode is truncated at step 7. Environment i draws its
  // episode seeds from Rng(seed, i).
  const std::string id = "Quadratic-m4-k2:horizon=7";
  const int n = 3;
  VecEnv venv(env_factory(id), n, 2, 42);
  venv.reset();
  std::vector<std::unique_ptr<Env>> singles;
  std::vector<Rng> seeds;
  std::vector<std::vector<double>> obs(n, std::vector<double>(4));
  for (int i = 0; i < n; ++i) {
    singles.push_back(make_env(id));
    seeds.emplace_back(42, static_cast<std::uint64_t>(i));
    singles.back()->reset(seeds.back().next_u64(), obs[static_cast<size_t>(i)]);
    for (int k = 0; k < 4; ++k)
      EXPECT_EQ(venv.obs()(k, i), obs[static_cast<size_t>(i)][static_cast<size_t>(k)]);
  }
  Matrix actions = Matrix::Constant(4, n, 0.25f);
  std::vector<double> sums(n, 0.0);
  for (int s = 1; s <= 15; ++s) {
    venv.step(actions);
    int finished = 0;
    for (int i = 0; i < n; ++i) {
      auto& o = obs[static_cast<size_t>(i)];
      const std::vector<double> a(4, 0.25);
      const StepResult r = singles[static_cast<size_t>(i)]->step(a, o);
      sums[static_cast<size_t>(i)] += r.reward;
      EXPECT_EQ(venv.rewards()[i], r.reward);
      EXPECT_EQ(venv.truncated()[static_cast<size_t>(i)] != 0, r.truncated);
      EXPECT_EQ(r.truncated, s % 7 == 0);
      if (r.truncated) {
        for (int k = 0; k < 4; ++k) EXPECT_EQ(venv.final_obs()(k, i), o[static_cast<size_t>(k)]);
        singles[static_cast<size_t>(i)]->reset(seeds[static_cast<size_t>(i)].next_u64(), o);
        ++finished;
      }
      for (int k = 0; k < 4; ++k) EXPECT_EQ(venv.obs()(k, i), o[static_cast<size_t>(k)]);
    }
    ASSERT_EQ(static_cast<int>(venv.finished().size()), finished);
    for (const auto& ep : venv.finished()) {
      EXPECT_EQ(ep.length, 7);
      EXPECT_FALSE(ep.terminated);
      EXPECT_DOUBLE_EQ(ep.episode_return, sums[static_cast<size_t>(ep.env)]);
      sums[static_cast<size_t>(ep.env)] = 0.0;
    }
  }
}

TEST(VecEnv, RejectsBadShapesAndBadActions) {
  VecEnv venv(env_factory("Hopper-v4"), 2, 2, 0);
  venv.reset();
  EXPECT_THROW(venv.step(Matrix::Zero(2, 2)), Error);
  Matrix bad = Matrix::Zero(3, 2);
  bad(1, 1) = std::numeric_limits<Scalar>::quiet_NaN();
  try {
    venv.step(bad);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("action[1] is not finite"), std::string::npos);
  }
  EXPECT_THROW(VecEnv(env_factory("Hopper-v4"), 0, 1, 0), Error);
  EXPECT_THROW(env_factory("Nope-v1"), Error);
}

TEST(VecEnv, RandomStatesRoundTrip) {
  VecEnv a(env_factory("Quadratic-m4-k2:horizon=3"), 2, 1, 5);
  a.reset();
  Matrix act = Matrix::Zero(4, 2);
  for (int s = 0; s < 4; ++s) a.step(act);
  VecEnv b(env_factory("Quadratic-m4-k2:horizon=3"), 2, 1, 77);
  b.set_rng_states(a.rng_states());
  // Both now draw the same next episode seeds.
  a.reset();
  b.reset();
  EXPECT_TRUE(a.obs() == b.obs());
  EXPECT_THROW(b.set_rng_states({}), Error);
}

}  // namespace
}  // namespace posa::env
