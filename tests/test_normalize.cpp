// Tests for posa::env::RunningMeanStd, ObsNormalizer and RewardScaler:
// exactness against direct computations, merging, clipping, frozen
// statistics, checkpoints and shape checks.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "error_matchers.hpp"
#include "posa/core/error.hpp"
#include "posa/core/rng.hpp"
#include "posa/env/normalize.hpp"
#include "posa/io/bytes.hpp"

namespace {

using posa::Index;
using posa::MatrixD;
using posa::Rng;
using posa::VectorD;
using posa::env::ObsNormalizer;
using posa::env::RewardScaler;
using Stats = posa::env::RunningMeanStd;

using posa::testing::error_message;
using posa::testing::expect_error;

void expect_rel_near(double actual, double expected, double tol, const std::string& what) {
  EXPECT_LE(std::abs(actual - expected), tol * std::abs(expected))
      << what << ": " << actual << " vs " << expected;
}

// Columns of independent normals, row r scaled by scale[r] and shifted by offset[r].
MatrixD random_batch(Rng& rng, Index n, const VectorD& offset, const VectorD& scale) {
  MatrixD m(offset.size(), n);
  for (Index j = 0; j < n; ++j)
    for (Index r = 0; r < m.rows(); ++r) m(r, j) = offset[r] + scale[r] * rng.normal();
  return m;
}

// Many batches of varying sizes, with every seventh of size 1.
std::vector<MatrixD> random_batches(Rng& rng, int count, const VectorD& offset,
                                    const VectorD& scale) {
  std::vector<MatrixD> batches;
  for (int b = 0; b < count; ++b) {
    const auto n = b % 7 == 0 ? Index{1} : static_cast<Index>(rng.below(40) + 1);
    batches.push_back(random_batch(rng, n, offset, scale));
  }
  return batches;
}

MatrixD concatenate(const std::vector<MatrixD>& batches) {
  Index total = 0;
  for (const auto& b : batches) total += b.cols();
  MatrixD all(batches.front().rows(), total);
  Index at = 0;
  for (const auto& b : batches) {
    all.middleCols(at, b.cols()) = b;
    at += b.cols();
  }
  return all;
}

// Two-pass mean and population variance of the columns of `all`.
void two_pass(const MatrixD& all, VectorD& mean, VectorD& var) {
  const auto n = static_cast<double>(all.cols());
  mean = all.rowwise().sum() / n;
  var = (all.colwise() - mean).array().square().rowwise().sum().matrix() / n;
}

void expect_same_stats(const Stats& a, const Stats& b) {
  EXPECT_EQ(a.count(), b.count());
  EXPECT_EQ(a.mean(), b.mean());
  EXPECT_EQ(a.var(), b.var());
}

const VectorD kOffset = (VectorD(4) << 10.0, -250.0, 3.5, 1e3).finished();
const VectorD kScale = (VectorD(4) << 1.0, 20.0, 0.1, 50.0).finished();

// ---------------------------------------------------------------------------
// RunningMeanStd

TEST(RunningMeanStd, EmptyHasMeanZeroVarOneAndCountZero) {
  const Stats s(3);
  EXPECT_EQ(s.dim(), 3);
  EXPECT_EQ(s.count(), 0.0);
  EXPECT_EQ(s.mean(), VectorD::Zero(3));
  EXPECT_EQ(s.var(), VectorD::Ones(3));
}

TEST(RunningMeanStd, FirstUpdateIsTheBatchStatisticsWithoutPrior) {
  Stats s(2);
  s.update((MatrixD(2, 1) << 5.0, -3.0).finished());
  EXPECT_EQ(s.count(), 1.0);
  EXPECT_EQ(s.mean(), (VectorD(2) << 5.0, -3.0).finished());
  EXPECT_EQ(s.var(), VectorD::Zero(2));
  s.update(MatrixD(2, 0));  // an empty batch changes nothing
  EXPECT_EQ(s.count(), 1.0);
  s.update((MatrixD(2, 1) << 7.0, -3.0).finished());
  EXPECT_EQ(s.count(), 2.0);
  EXPECT_DOUBLE_EQ(s.mean()[0], 6.0);
  EXPECT_DOUBLE_EQ(s.var()[0], 1.0);  // population variance of {5, 7}
  EXPECT_DOUBLE_EQ(s.var()[1], 0.0);
}

TEST(RunningMeanStd, MatchesTwoPassOverAllBatches) {
  Rng rng(11);
  const auto batches = random_batches(rng, 300, kOffset, kScale);
  Stats s(4);
  for (const auto& b : batches) s.update(b);
  const MatrixD all = concatenate(batches);
  VectorD mean, var;
  two_pass(all, mean, var);
  EXPECT_EQ(s.count(), static_cast<double>(all.cols()));
  for (Index r = 0; r < 4; ++r) {
    expect_rel_near(s.mean()[r], mean[r], 1e-10, "mean " + std::to_string(r));
    expect_rel_near(s.var()[r], var[r], 1e-10, "var " + std::to_string(r));
  }
}

TEST(RunningMeanStd, AcceptsBlocksOfLargerMatrices) {
  Rng rng(12);
  const MatrixD big = random_batch(rng, 50, kOffset, kScale);
  Stats a(2), b(2);
  a.update(big.block(1, 10, 2, 20));  // a strided view
  b.update(MatrixD(big.block(1, 10, 2, 20)));
  expect_same_stats(a, b);
}

TEST(RunningMeanStd, MergeOfDisjointSplitsEqualsOneAccumulator) {
  Rng rng(13);
  const auto batches = random_batches(rng, 200, kOffset, kScale);
  Stats all(4);
  std::vector<Stats> parts(3, Stats(4));
  for (std::size_t b = 0; b < batches.size(); ++b) {
    all.update(batches[b]);
    parts[(b * 7 + b / 5) % 3].update(batches[b]);
  }
  Stats left = parts[0];  // (p0 + p1) + p2
  left.merge(parts[1]);
  left.merge(parts[2]);
  Stats right = parts[1];  // p2 + (p1 + p0): order does not matter either
  right.merge(parts[0]);
  Stats p2 = parts[2];
  p2.merge(right);
  for (const Stats* merged : {&left, &p2}) {
    EXPECT_EQ(merged->count(), all.count());
    for (Index r = 0; r < 4; ++r) {
      expect_rel_near(merged->mean()[r], all.mean()[r], 1e-12, "mean " + std::to_string(r));
      expect_rel_near(merged->var()[r], all.var()[r], 1e-12, "var " + std::to_string(r));
    }
  }
}

TEST(RunningMeanStd, MergeWithEmptyIsANoOp) {
  Rng rng(14);
  Stats a(4);
  for (const auto& b : random_batches(rng, 20, kOffset, kScale)) a.update(b);
  Stats x = a;
  x.merge(Stats(4));
  expect_same_stats(x, a);
  Stats empty(4);
  empty.merge(a);
  expect_same_stats(empty, a);
  Stats both(4);
  both.merge(Stats(4));
  expect_same_stats(both, Stats(4));
}

TEST(RunningMeanStd, SaveLoadRoundTrip) {
  Rng rng(15);
  Stats a(4);
  for (const auto& b : random_batches(rng, 30, kOffset, kScale)) a.update(b);
  posa::io::ByteWriter w;
  a.save(w);
  const std::vector<std::uint8_t> bytes = w.take();
  Stats b(4);
  posa::io::ByteReader in(bytes, "test");
  b.load(in);
  in.expect_end();
  expect_same_stats(b, a);
  // The loaded accumulator continues exactly as the original.
  const MatrixD more = random_batch(rng, 9, kOffset, kScale);
  a.update(more);
  b.update(more);
  expect_same_stats(b, a);
}

TEST(RunningMeanStd, LoadRejectsOtherDimensionAndTruncation) {
  Stats a(4);
  a.update(MatrixD::Ones(4, 3));
  posa::io::ByteWriter w;
  a.save(w);
  const std::vector<std::uint8_t> bytes = w.take();
  Stats wrong(5);
  expect_error(
      [&] {
        posa::io::ByteReader in(bytes, "test");
        wrong.load(in);
      },
      {"4x1", "5x1"});
  expect_same_stats(wrong, Stats(5));  // unchanged by the failed load
  const std::vector<std::uint8_t> cut(bytes.begin(), bytes.end() - 3);
  Stats b(4);
  expect_error(
      [&] {
        posa::io::ByteReader in(cut, "test");
        b.load(in);
      },
      {"truncated"});
  expect_same_stats(b, Stats(4));
}

TEST(RunningMeanStd, RejectsDimensionMismatch) {
  Stats s(4);
  expect_error([&] { s.update(MatrixD::Zero(3, 2)); }, {"3 rows", "4"});
  expect_error([&] { s.merge(Stats(2)); }, {"dimension 2", "expected 4"});
  EXPECT_EQ(s.count(), 0.0);
}

// ---------------------------------------------------------------------------
// ObsNormalizer

const VectorD kObsOffset = (VectorD(3) << 1e4, -500.0, 3.0).finished();
const VectorD kObsScale = (VectorD(3) << 1e3, 0.01, 50.0).finished();

TEST(ObsNormalizer, StandardisesDataWithLargeOffsetsAndScales) {
  Rng rng(21);
  ObsNormalizer norm(3);
  posa::Matrix out;
  for (int b = 0; b < 100; ++b)
    norm.normalize(random_batch(rng, 32, kObsOffset, kObsScale), out, true);
  EXPECT_EQ(norm.stats().count(), 3200.0);
  const MatrixD test = random_batch(rng, 4000, kObsOffset, kObsScale);
  norm.normalize(test, out, false);
  ASSERT_EQ(out.rows(), 3);
  ASSERT_EQ(out.cols(), 4000);
  const MatrixD z = out.cast<double>();
  VectorD mean, var;
  two_pass(z, mean, var);
  for (Index r = 0; r < 3; ++r) {
    EXPECT_NEAR(mean[r], 0.0, 0.1) << "row " << r;
    EXPECT_NEAR(std::sqrt(var[r]), 1.0, 0.1) << "row " << r;
  }
  // Each entry is the formula, in double, rounded to float.
  const auto& s = norm.stats();
  for (Index j = 0; j < 5; ++j)
    for (Index r = 0; r < 3; ++r) {
      const double expected =
          std::clamp((test(r, j) - s.mean()[r]) / std::sqrt(s.var()[r] + 1e-8), -10.0, 10.0);
      EXPECT_EQ(out(r, j), static_cast<float>(expected)) << r << "," << j;
    }
}

TEST(ObsNormalizer, UpdatesStatisticsBeforeNormalising) {
  Rng rng(26);
  ObsNormalizer norm(3);
  posa::Matrix out;
  const MatrixD obs = random_batch(rng, 64, kObsOffset, kObsScale);
  norm.normalize(obs, out, true);  // normalised with the statistics of obs itself
  VectorD mean, var;
  two_pass(obs, mean, var);
  for (Index j = 0; j < obs.cols(); ++j)
    for (Index r = 0; r < 3; ++r) {
      const double expected = (obs(r, j) - mean[r]) / std::sqrt(var[r] + 1e-8);
      EXPECT_NEAR(out(r, j), expected, 1e-5) << r << "," << j;
    }
}

TEST(ObsNormalizer, EmptyStatisticsAreTheIdentity) {
  ObsNormalizer norm(2);
  const MatrixD obs = (MatrixD(2, 2) << 1.5, -2.0, 0.25, 8.0).finished();
  posa::Matrix out;
  norm.normalize(obs, out, false);
  EXPECT_EQ(norm.stats().count(), 0.0);
  for (Index j = 0; j < 2; ++j)
    for (Index r = 0; r < 2; ++r)
      EXPECT_EQ(out(r, j), static_cast<float>(obs(r, j) / std::sqrt(1.0 + 1e-8)));
}

TEST(ObsNormalizer, ClipsOutliers) {
  Rng rng(22);
  const VectorD zero = VectorD::Zero(2), one = VectorD::Ones(2);
  ObsNormalizer norm(2);
  ObsNormalizer tight(2, 3.0);
  posa::Matrix out;
  const MatrixD data = random_batch(rng, 1000, zero, one);
  norm.normalize(data, out, true);
  tight.normalize(data, out, true);
  const MatrixD obs = (MatrixD(2, 2) << 1e6, 0.5, -1e6, -0.5).finished();
  norm.normalize(obs, out, false);
  EXPECT_EQ(out(0, 0), 10.0f);
  EXPECT_EQ(out(1, 0), -10.0f);
  EXPECT_LT(std::abs(out(0, 1)), 1.0f);
  EXPECT_GT(std::abs(out(0, 1)), 0.0f);
  tight.normalize(obs, out, false);
  EXPECT_EQ(out(0, 0), 3.0f);
  EXPECT_EQ(out(1, 0), -3.0f);
  EXPECT_LT(std::abs(out(1, 1)), 3.0f);
}

TEST(ObsNormalizer, UpdateFalseLeavesStatisticsUnchanged) {
  Rng rng(23);
  ObsNormalizer norm(3);
  posa::Matrix out;
  norm.normalize(random_batch(rng, 50, kObsOffset, kObsScale), out, true);
  const Stats before = norm.stats();
  const VectorD other = VectorD::Constant(3, 7.0);
  norm.normalize(random_batch(rng, 20, other, other), out, false);
  expect_same_stats(norm.stats(), before);
  norm.normalize(random_batch(rng, 20, other, other), out, true);
  EXPECT_EQ(norm.stats().count(), 70.0);
}

TEST(ObsNormalizer, ResizesOutputAndReusesItsBuffer) {
  Rng rng(24);
  ObsNormalizer norm(3);
  posa::Matrix out(1, 1);
  norm.normalize(random_batch(rng, 8, kObsOffset, kObsScale), out, true);
  ASSERT_EQ(out.rows(), 3);
  ASSERT_EQ(out.cols(), 8);
  const float* buffer = out.data();
  norm.normalize(random_batch(rng, 8, kObsOffset, kObsScale), out, true);
  EXPECT_EQ(out.data(), buffer);
}

TEST(ObsNormalizer, SaveLoadRoundTrip) {
  Rng rng(25);
  ObsNormalizer a(3);
  posa::Matrix out_a, out_b;
  a.normalize(random_batch(rng, 40, kObsOffset, kObsScale), out_a, true);
  posa::io::ByteWriter w;
  a.save(w);
  const std::vector<std::uint8_t> bytes = w.take();
  ObsNormalizer b(3);
  posa::io::ByteReader in(bytes, "test");
  b.load(in);
  in.expect_end();
  expect_same_stats(b.stats(), a.stats());
  const MatrixD obs = random_batch(rng, 6, kObsOffset, kObsScale);
  a.normalize(obs, out_a, true);
  b.normalize(obs, out_b, true);
  EXPECT_EQ(out_a, out_b);
}

TEST(ObsNormalizer, RejectsWrongObservationSize) {
  ObsNormalizer norm(3);
  posa::Matrix out;
  expect_error([&] { norm.normalize(MatrixD::Zero(4, 2), out, true); }, {"4 rows", "3"});
  EXPECT_EQ(norm.stats().count(), 0.0);
}

// ---------------------------------------------------------------------------
// RewardScaler

// Direct re-implementation: keeps every return the statistics have seen.
struct ReferenceScaler {
  double gamma, clip, eps;
  std::vector<double> ret;
  std::vector<double> seen;

  std::vector<double> scale(const std::vector<double>& r, const std::vector<std::uint8_t>& done,
                            bool update) {
    for (std::size_t i = 0; i < ret.size(); ++i) {
      ret[i] = ret[i] * gamma + r[i];
      if (update) seen.push_back(ret[i]);
    }
    double mean = 0.0, var = 1.0;
    if (!seen.empty()) {
      mean = 0.0;
      for (double x : seen) mean += x;
      mean /= static_cast<double>(seen.size());
      var = 0.0;
      for (double x : seen) var += (x - mean) * (x - mean);
      var /= static_cast<double>(seen.size());
    }
    std::vector<double> out(ret.size());
    for (std::size_t i = 0; i < ret.size(); ++i) {
      out[i] = std::clamp(r[i] / std::sqrt(var + eps), -clip, clip);
      if (done[i] != 0) ret[i] = 0.0;
    }
    return out;
  }
};

VectorD to_vector(const std::vector<double>& v) {
  return Eigen::Map<const VectorD>(v.data(), static_cast<Index>(v.size()));
}

TEST(RewardScaler, MatchesReferenceLoopWithResetsAndClipping) {
  constexpr int kEnvs = 3, kSteps = 12;
  constexpr double kGamma = 0.9, kClip = 1.5;
  RewardScaler scaler(kEnvs, kGamma, kClip);
  ReferenceScaler ref{kGamma, kClip, 1e-8, std::vector<double>(kEnvs, 0.0), {}};
  Rng rng(31);
  VectorD scaled(kEnvs);
  int clipped = 0, resets = 0;
  for (int t = 0; t < kSteps; ++t) {
    std::vector<double> r(kEnvs);
    for (auto& x : r) x = rng.uniform(-1.0, 2.0);
    if (t == 7) r[1] = 20.0;  // a spike beyond the clip
    std::vector<std::uint8_t> done(kEnvs, 0);
    if (t == 2 || t == 8) done[0] = 1;
    if (t == 5) done[1] = done[2] = 1;
    const std::vector<double> expected = ref.scale(r, done, true);
    scaler.scale(to_vector(r), done, scaled, true);
    for (int i = 0; i < kEnvs; ++i) {
      const double e = expected[static_cast<std::size_t>(i)];
      EXPECT_NEAR(scaled[i], e, 1e-12 * std::max(1.0, std::abs(e))) << "t=" << t << " env " << i;
      clipped += std::abs(e) == kClip ? 1 : 0;
      const double ret = ref.ret[static_cast<std::size_t>(i)];
      if (done[static_cast<std::size_t>(i)] != 0) {
        EXPECT_EQ(scaler.returns()[i], 0.0) << "t=" << t << " env " << i;
        ++resets;
      } else {
        EXPECT_NEAR(scaler.returns()[i], ret, 1e-12 * std::max(1.0, std::abs(ret)));
      }
    }
  }
  EXPECT_GT(clipped, 0);               // the test exercises the clip ...
  EXPECT_LT(clipped, kEnvs * kSteps);  // ... without clipping everything
  EXPECT_EQ(resets, 4);
  EXPECT_EQ(scaler.stats().count(), static_cast<double>(kEnvs * kSteps));
}

TEST(RewardScaler, UpdateFalseFreezesStatistics) {
  constexpr int kEnvs = 4;
  constexpr double kGamma = 0.99;
  RewardScaler scaler(kEnvs, kGamma);
  Rng rng(32);
  VectorD scaled(kEnvs);
  const std::vector<std::uint8_t> no_dones(kEnvs, 0);
  for (int t = 0; t < 5; ++t) {
    const VectorD r = VectorD::NullaryExpr(kEnvs, [&] { return rng.uniform(0.0, 3.0); });
    scaler.scale(r, no_dones, scaled, true);
  }
  const Stats before = scaler.stats();
  const VectorD returns = scaler.returns();
  const VectorD r = VectorD::NullaryExpr(kEnvs, [&] { return rng.uniform(0.0, 3.0); });
  scaler.scale(r, no_dones, scaled, false);
  expect_same_stats(scaler.stats(), before);
  const double sd = std::sqrt(before.var()[0] + 1e-8);
  for (int i = 0; i < kEnvs; ++i) {
    EXPECT_DOUBLE_EQ(scaled[i], std::clamp(r[i] / sd, -10.0, 10.0));
    EXPECT_DOUBLE_EQ(scaler.returns()[i], returns[i] * kGamma + r[i]);  // returns still advance
  }
  scaler.scale(r, no_dones, scaled, true);
  EXPECT_EQ(scaler.stats().count(), before.count() + kEnvs);
}

TEST(RewardScaler, EmptyStatisticsDivideByOne) {
  RewardScaler scaler(2);
  VectorD scaled(2);
  scaler.scale((VectorD(2) << 0.5, -30.0).finished(), {0, 0}, scaled, false);
  EXPECT_DOUBLE_EQ(scaled[0], 0.5 / std::sqrt(1.0 + 1e-8));
  EXPECT_EQ(scaled[1], -10.0);
  EXPECT_EQ(scaler.stats().count(), 0.0);
}

TEST(RewardScaler, SaveLoadRoundTrip) {
  constexpr int kEnvs = 3;
  RewardScaler a(kEnvs);
  Rng rng(33);
  VectorD sa(kEnvs), sb(kEnvs);
  const std::vector<std::uint8_t> dones{0, 1, 0};
  for (int t = 0; t < 4; ++t) a.scale(VectorD::Constant(kEnvs, rng.uniform()), dones, sa, true);
  posa::io::ByteWriter w;
  a.save(w);
  const std::vector<std::uint8_t> bytes = w.take();
  RewardScaler b(kEnvs);
  posa::io::ByteReader in(bytes, "test");
  b.load(in);
  in.expect_end();
  expect_same_stats(b.stats(), a.stats());
  EXPECT_EQ(b.returns(), a.returns());
  const VectorD r = (VectorD(kEnvs) << 0.3, -0.7, 1.1).finished();
  a.scale(r, dones, sa, true);
  b.scale(r, dones, sb, true);
  EXPECT_EQ(sa, sb);
  RewardScaler wrong(kEnvs + 1);
  expect_error(
      [&] {
        posa::io::ByteReader again(bytes, "test");
        wrong.load(again);
      },
      {"3x1", "4x1"});
}

TEST(RewardScaler, RejectsWrongSizes) {
  RewardScaler scaler(3);
  VectorD scaled(3), small(2);
  const std::vector<std::uint8_t> dones(3, 0), few(2, 0);
  expect_error([&] { scaler.scale(VectorD::Zero(2), dones, scaled); }, {"2 rewards", "3 env"});
  expect_error([&] { scaler.scale(VectorD::Zero(3), few, scaled); }, {"2 done", "3 env"});
  expect_error([&] { scaler.scale(VectorD::Zero(3), dones, small); }, {"size 2", "3 env"});
  EXPECT_EQ(scaler.stats().count(), 0.0);
  EXPECT_EQ(scaler.returns(), VectorD::Zero(3));
}

}  // namespace
