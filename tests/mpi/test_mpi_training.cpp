// Distributed training under mpirun (run by ctest with 2 ranks): every
// test runs on every rank, and the ranks compare what they hold through
// the communicator, so that each rank checks the others.

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "../param_names.hpp"
#include "../small_spec.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/core/error.hpp"
#include "posa/core/rng.hpp"
#include "posa/dist/communicator.hpp"
#include "posa/dist/stats_sync.hpp"
#include "posa/io/checkpoint.hpp"

namespace posa {
namespace {

dist::Communicator& comm() {
  return dist::world();
}

// Every rank's copy of `mine` (which must have the same length on all
// ranks, checked first).
std::vector<std::vector<double>> gather_all(const std::vector<double>& mine) {
  const auto ranks = static_cast<size_t>(comm().size());
  const double len = static_cast<double>(mine.size());
  std::vector<double> lens(ranks);
  comm().all_gather(&len, 1, lens.data());
  for (double l : lens) EXPECT_EQ(l, len) << "ranks hold vectors of different lengths";
  if (lens != std::vector<double>(ranks, len)) return {};
  std::vector<double> flat(ranks * mine.size());
  comm().all_gather(mine.data(), static_cast<Index>(mine.size()), flat.data());
  std::vector<std::vector<double>> out;
  for (size_t r = 0; r < ranks; ++r)
    out.emplace_back(flat.begin() + static_cast<long>(r * mine.size()),
                     flat.begin() + static_cast<long>((r + 1) * mine.size()));
  return out;
}

template <class V>
void append(std::vector<double>& out, const V& v) {
  for (Index i = 0; i < v.size(); ++i) out.push_back(static_cast<double>(v.data()[i]));
}

void append_stats(std::vector<double>& out, const env::RunningMeanStd& s) {
  std::vector<double> packed(static_cast<size_t>(s.packed_size()));
  s.pack(packed.data());
  out.insert(out.end(), packed.begin(), packed.end());
}

// What must be identical on all ranks: parameters, normalisers, partition.
std::vector<double> shared_state(const algo::Trainer& t) {
  std::vector<double> out;
  append(out, t.policy().params());
  append(out, t.value_params());
  append(out, t.critic_params());
  append_stats(out, t.obs_normalizer().stats());
  append_stats(out, t.reward_scaler().stats());
  for (int d = 0; d < t.policy().partition().num_dims(); ++d)
    out.push_back(t.policy().partition().block_of(d));
  if (const auto* learner = t.partition_learner()) append(out, learner->smoothed());
  return out;
}

// Asserts that every rank holds bit-identical copies of `mine`.
void expect_identical_on_all_ranks(const std::vector<double>& mine, const std::string& what) {
  const auto all = gather_all(mine);
  for (size_t r = 1; r < all.size(); ++r) {
    size_t differing = 0;
    for (size_t i = 0; i < mine.size(); ++i)
      if (!(all[r][i] == all[0][i]) && !(std::isnan(all[r][i]) && std::isnan(all[0][i])))
        ++differing;
    EXPECT_EQ(differing, 0u) << what << ": rank " << r << " differs from rank 0 in " << differing
                             << " of " << mine.size() << " values";
  }
}

algo::RunSpec small_config(const std::string& env, const std::string& estimator, int iterations) {
  // 512 steps per iteration over all ranks.
  algo::RunSpec c = testing::small_spec(env, estimator, iterations, 512);
  c.threads = 1;
  c.seed = 11;
  c.critic_epochs = 2;
  c.critic_minibatches = 4;
  // A learned partition that changes within the test's few iterations.
  c.partition_warmup = 1;
  c.partition_patience = 1;
  return c;
}

TEST(Mpi, RunsOnSeveralRanks) {
  // Everything below is trivially true on one rank.
  ASSERT_TRUE(dist::launched_by_mpi());
  EXPECT_GE(comm().size(), 2);
}

TEST(Mpi, CollectivesCombineEveryRanksData) {
  const int rank = comm().rank(), size = comm().size();
  std::vector<float> f{1.0f * static_cast<float>(rank + 1), 0.5f, -2.0f};
  comm().sum(f.data(), 3);
  const float n = static_cast<float>(size);
  EXPECT_EQ(f[0], n * (n + 1) / 2);
  EXPECT_EQ(f[1], 0.5f * n);
  EXPECT_EQ(f[2], -2.0f * n);
  std::vector<double> d{static_cast<double>(rank) * 0.25};
  comm().sum(d.data(), 1);
  EXPECT_DOUBLE_EQ(d[0], 0.25 * (size - 1) * size / 2);
  EXPECT_TRUE(comm().any(rank == size - 1));
  EXPECT_FALSE(comm().any(false));

  const double mine[2] = {static_cast<double>(rank), 10.0 + rank};
  std::vector<double> all(2 * static_cast<size_t>(size));
  comm().all_gather(mine, 2, all.data());
  for (int r = 0; r < size; ++r) {
    EXPECT_EQ(all[2 * static_cast<size_t>(r)], r);
    EXPECT_EQ(all[2 * static_cast<size_t>(r) + 1], 10.0 + r);
  }

  // Byte messages of different lengths per rank.
  const std::vector<std::uint8_t> bytes(static_cast<size_t>(rank + 1),
                                        static_cast<std::uint8_t>(rank));
  const auto gathered = comm().gather_bytes(bytes);
  if (rank == 0) {
    ASSERT_EQ(gathered.size(), static_cast<size_t>(size));
    for (int r = 0; r < size; ++r)
      EXPECT_EQ(
          gathered[static_cast<size_t>(r)],
          std::vector<std::uint8_t>(static_cast<size_t>(r + 1), static_cast<std::uint8_t>(r)));
  } else {
    EXPECT_TRUE(gathered.empty());
  }
  std::vector<std::uint8_t> message = rank == 0 ? std::vector<std::uint8_t>{7, 8, 9} : bytes;
  comm().broadcast_bytes(message);
  EXPECT_EQ(message, (std::vector<std::uint8_t>{7, 8, 9}));
}

// Rank r's observations in iteration `it`: a batch whose size and scale
// differ by rank and iteration.
MatrixD rank_data(int rank, int it) {
  Rng rng(99, static_cast<std::uint64_t>(100 * rank + it));
  MatrixD x(3, 5 + 7 * rank + it);
  for (Index j = 0; j < x.cols(); ++j)
    for (Index i = 0; i < 3; ++i)
      x(i, j) = (1.0 + rank) * rng.normal() + 10.0 * static_cast<double>(i) + it;
  return x;
}

TEST(Mpi, MergedNormaliserStatisticsAreThoseOfAllTheData) {
  const int rank = comm().rank(), size = comm().size();
  env::RunningMeanStd in_use(3);
  dist::StatsSync sync(3);
  sync.agree(in_use);
  std::vector<std::vector<double>> all_columns;  // every rank's data, computed here independently
  for (int it = 0; it < 3; ++it) {
    // Several updates per iteration, as one per environment step.
    const MatrixD mine = rank_data(rank, it);
    for (Index j0 = 0; j0 < mine.cols(); j0 += 4) {
      const Index n = std::min<Index>(4, mine.cols() - j0);
      in_use.update(mine.middleCols(j0, n));
      sync.pending().update(mine.middleCols(j0, n));
    }
    sync.synchronize(comm(), in_use);
    for (int r = 0; r < size; ++r) {
      const MatrixD x = rank_data(r, it);
      for (Index j = 0; j < x.cols(); ++j) all_columns.push_back({x(0, j), x(1, j), x(2, j)});
    }
    // Two-pass mean and population variance of all ranks' data so far.
    const auto count = static_cast<double>(all_columns.size());
    ASSERT_EQ(in_use.count(), count);
    for (Index i = 0; i < 3; ++i) {
      long double mean = 0;
      for (const auto& c : all_columns) mean += c[static_cast<size_t>(i)];
      mean /= count;
      long double var = 0;
      for (const auto& c : all_columns)
        var += (c[static_cast<size_t>(i)] - mean) * (c[static_cast<size_t>(i)] - mean);
      var /= count;
      EXPECT_NEAR(in_use.mean()[i], static_cast<double>(mean),
                  1e-12 * std::abs(static_cast<double>(mean)));
      EXPECT_NEAR(in_use.var()[i], static_cast<double>(var), 1e-12 * static_cast<double>(var));
    }
    std::vector<double> packed;
    append_stats(packed, in_use);
    expect_identical_on_all_ranks(packed, "merged statistics");
  }
}

struct Case {
  const char* env;
  const char* estimator;
};

class RanksStayIdentical : public ::testing::TestWithParam<Case> {};

TEST_P(RanksStayIdentical, AfterEveryIteration) {
  algo::Trainer t(small_config(GetParam().env, GetParam().estimator, 4), &comm());
  EXPECT_EQ(t.spec().ranks, comm().size());
  for (int it = 0; it < 4; ++it) {
    const algo::IterationStats s = t.iterate();
    expect_identical_on_all_ranks(shared_state(t), "iteration " + std::to_string(it + 1));
    // The logged statistics are the ranks' combined ones.
    expect_identical_on_all_ranks({s.episode_return_mean, static_cast<double>(s.episodes),
                                   s.policy_loss, s.value_loss, s.grad_norm, s.critic_loss},
                                  "logged statistics");
    EXPECT_EQ(s.total_steps, 512L * (it + 1));
  }
  // Each rank collected its own data: the ranks' current observations differ.
  std::vector<double> obs;
  append(obs, t.current_obs());
  const auto all = gather_all(obs);
  for (size_t r = 1; r < all.size(); ++r) EXPECT_NE(all[r], all[0]) << "rank " << r;
}

INSTANTIATE_TEST_SUITE_P(Mpi, RanksStayIdentical,
                         ::testing::Values(Case{"Quadratic-m12-k3", "asdg"},
                                           Case{"Hopper-v4", "ppo"},
                                           Case{"Quadratic-m6-k2:horizon=50", "adfb"}),
                         [](const auto& info) {
                           return testing::env_estimator_name(info.param.env, info.param.estimator);
                         });

// A distributed update runs the two networks side by side on the pool with
// the ranks' average between them; it is the same arithmetic as one
// thread's, so the thread count does not change the run. With 40 action
// dimensions the value network's part takes a share of the policy's
// columns too.
TEST(Mpi, SameRunOnAnyThreadCount) {
  const algo::RunSpec one = small_config("Quadratic-m40-k8", "asdg", 3);
  algo::RunSpec two = one;
  two.threads = 2;
  algo::Trainer a(one, &comm()), b(two, &comm());
  const Index mb = one.minibatch_size();
  EXPECT_LT(algo::policy_share_columns(mb, a.policy().num_params(), a.value_params().size()), mb);
  for (int it = 0; it < 3; ++it) {
    const algo::IterationStats sa = a.iterate(), sb = b.iterate();
    EXPECT_EQ(sa.policy_loss, sb.policy_loss) << "iteration " << it + 1;
    EXPECT_EQ(sa.grad_norm, sb.grad_norm) << "iteration " << it + 1;
    EXPECT_EQ(shared_state(a), shared_state(b)) << "iteration " << it + 1;
  }
}

// The KL-targeted learning rate follows the KL averaged over the ranks,
// so every rank keeps the same rate (and the same parameters).
TEST(Mpi, KlTargetedRateIsTheSameOnEveryRank) {
  algo::RunSpec c = small_config("Hopper-v4", "ppo", 4);
  c.anneal_lr = false;
  c.kl_target = 1e-8;  // far below any update's KL: the rate falls by 1.5 each iteration
  c.lr_min = 1e-5;
  algo::Trainer t(c, &comm());
  double expected = c.learning_rate;
  for (int it = 0; it < 4; ++it) {
    const algo::IterationStats s = t.iterate();
    EXPECT_DOUBLE_EQ(s.learning_rate, expected) << "iteration " << it + 1;
    expected /= 1.5;
    expect_identical_on_all_ranks({s.learning_rate, s.approx_kl}, "learning rate and KL");
    expect_identical_on_all_ranks(shared_state(t), "iteration " + std::to_string(it + 1));
  }
}

TEST(Mpi, ResumedRunMatchesAnUninterruptedOne) {
  const algo::RunSpec c = small_config("Hopper-v4", "asdg", 5);
  algo::Trainer straight(c, &comm());
  while (!straight.done()) straight.iterate();

  algo::Trainer first(c, &comm());
  for (int i = 0; i < 2; ++i) first.iterate();
  // Rank 0's checkpoint, through the file encoding, broadcast as posa
  // train does.
  const io::Checkpoint ck = first.checkpoint();
  std::vector<std::uint8_t> bytes = comm().rank() == 0 ? ck.encode() : std::vector<std::uint8_t>{};
  comm().broadcast_bytes(bytes);
  const io::Checkpoint decoded = io::Checkpoint::decode(bytes, "test checkpoint");
  auto resumed = algo::Trainer::from_checkpoint(decoded, &comm());
  EXPECT_EQ(resumed->iteration(), 2);
  while (!resumed->done()) resumed->iterate();
  // Bit for bit what the uninterrupted run holds, on every rank.
  const std::vector<double> a = shared_state(straight), b = shared_state(*resumed);
  EXPECT_EQ(a, b);
  std::vector<double> obs_a, obs_b;
  append(obs_a, straight.current_obs());
  append(obs_b, resumed->current_obs());
  EXPECT_EQ(obs_a, obs_b);

  // The checkpoint of a distributed run cannot be resumed by a different
  // number of processes.
  try {
    algo::Trainer::from_checkpoint(decoded, &dist::single_process());
    ADD_FAILURE() << "resumed a " << comm().size() << "-rank checkpoint in one process";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("mpirun -np " + std::to_string(comm().size())),
              std::string::npos)
        << e.what();
  }
}

// Final return (mean of the last 3 iterations' episode returns) of a ppo
// run on the quadratic task.
double final_return(algo::Trainer& t) {
  std::vector<double> r;
  while (!t.done()) r.push_back(t.iterate().episode_return_mean);
  return (r[r.size() - 1] + r[r.size() - 2] + r[r.size() - 3]) / 3.0;
}

TEST(Mpi, LearnsLikeOneProcessWithAllTheEnvironments) {
  // size ranks x 2 environments against one process with 2 size
  // environments; the same hyperparameters (rollout and minibatches over
  // all environments), 4 seeds each. The single-process runs are shared
  // out over the ranks and their results gathered.
  const int seeds = 4;
  algo::RunSpec c;
  c.env = "Quadratic-m10-k2";
  algo::set_setting(c, "estimator", "ppo");
  c.threads = 1;
  c.steps = 30 * 2048;
  std::vector<double> distributed, single(static_cast<size_t>(seeds), 0.0);
  for (int s = 1; s <= seeds; ++s) {
    c.seed = static_cast<std::uint64_t>(s);
    c.envs = 2;
    algo::Trainer t(c, &comm());
    distributed.push_back(final_return(t));
  }
  for (int s = 1; s <= seeds; ++s) {
    if ((s - 1) % comm().size() != comm().rank()) continue;
    c.seed = static_cast<std::uint64_t>(s);
    c.envs = 2 * comm().size();
    algo::Trainer t(c);
    single[static_cast<size_t>(s - 1)] = final_return(t);
  }
  comm().sum(single.data(), seeds);
  const auto mean_sd = [](const std::vector<double>& v) {
    double m = 0, q = 0;
    for (double x : v) m += x;
    m /= static_cast<double>(v.size());
    for (double x : v) q += (x - m) * (x - m);
    return std::pair{m, std::sqrt(q / static_cast<double>(v.size() - 1))};
  };
  const auto [md, sd_d] = mean_sd(distributed);
  const auto [ms, sd_s] = mean_sd(single);
  // Both learn (the untrained policy's return is about -178)...
  EXPECT_GT(md, -40.0);
  EXPECT_GT(ms, -40.0);
  // ...and to the same return, within 4 standard errors of the difference
  // (plus 0.5 against a degenerate spread).
  const double se = std::sqrt((sd_d * sd_d + sd_s * sd_s) / seeds);
  EXPECT_LT(std::abs(md - ms), 4 * se + 0.5) << "distributed " << md << " (sd " << sd_d
                                             << "), one process " << ms << " (sd " << sd_s << ")";
}

}  // namespace
}  // namespace posa

namespace {

class FailurePrinter : public ::testing::EmptyTestEventListener {
 public:
  explicit FailurePrinter(int rank) : rank_(rank) {}
  void OnTestPartResult(const ::testing::TestPartResult& result) override {
    if (!result.failed()) return;
    std::fprintf(stderr, "rank %d: %s:%d: failure\n%s\n", rank_,
                 result.file_name() != nullptr ? result.file_name() : "?", result.line_number(),
                 result.summary());
  }

 private:
  int rank_;
};

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  posa::dist::Communicator& comm = posa::dist::world();
  // Rank 0 prints the test log, the other ranks their failures only; every
  // rank's failures decide the exit code.
  if (comm.rank() != 0) {
    auto& listeners = ::testing::UnitTest::GetInstance()->listeners();
    delete listeners.Release(listeners.default_result_printer());
    listeners.Append(new FailurePrinter(comm.rank()));
  }
  const int rc = RUN_ALL_TESTS();
  const bool failed = comm.any(rc != 0);
  if (failed && comm.rank() == 0) std::fprintf(stderr, "a test failed on at least one rank\n");
  return failed ? 1 : 0;
}
