#include "posa/env/normalize.hpp"

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

#include "posa/core/error.hpp"
#include "posa/io/bytes.hpp"

namespace posa::env {
namespace {

// Folds statistics (mean b_mean, population variance b_var, b_count > 0)
// into (mean, var, count > 0), element by element with the parallel formula
// of Chan, Golub & LeVeque. Each element of b_* is read before the same
// element of mean/var is written, so b_* may alias them.
template <class BMean, class BVar>
void combine(VectorD& mean, VectorD& var, double count, const BMean& b_mean, const BVar& b_var,
             double b_count) {
  const double tot = count + b_count;
  const double cross = count * b_count / tot;
  for (Index i = 0; i < mean.size(); ++i) {
    const double delta = b_mean[i] - mean[i];
    const double m2 = var[i] * count + b_var[i] * b_count + delta * delta * cross;
    mean[i] += delta * b_count / tot;
    var[i] = m2 / tot;
  }
}

// Adds statistics of b_count > 0 samples to (mean, var, count >= 0).
template <class BMean, class BVar>
void absorb(VectorD& mean, VectorD& var, double& count, const BMean& b_mean, const BVar& b_var,
            double b_count) {
  if (count == 0.0) {
    mean = b_mean;
    var = b_var;
  } else {
    combine(mean, var, count, b_mean, b_var, b_count);
  }
  count += b_count;
}

std::string str(Index n) {
  return std::to_string(n);
}

}  // namespace

// ---------------------------------------------------------------------------
// RunningMeanStd

RunningMeanStd::RunningMeanStd(Index dim) {
  POSA_REQUIRE(dim >= 0, "RunningMeanStd: negative dimension " + str(dim));
  mean_ = VectorD::Zero(dim);
  var_ = VectorD::Ones(dim);
  batch_mean_ = VectorD::Zero(dim);
  batch_var_ = VectorD::Zero(dim);
}

void RunningMeanStd::update(const Eigen::Ref<const MatrixD>& batch) {
  POSA_REQUIRE(batch.rows() == dim(), "RunningMeanStd::update: batch has " + str(batch.rows()) +
                                          " rows, expected the dimension " + str(dim()));
  const Index n = batch.cols();
  if (n == 0) return;
  // Two passes over the batch, column by column (contiguous), into the
  // preallocated scratch vectors.
  batch_mean_.setZero();
  for (Index j = 0; j < n; ++j) batch_mean_ += batch.col(j);
  batch_mean_ /= static_cast<double>(n);
  batch_var_.setZero();
  for (Index j = 0; j < n; ++j) batch_var_.array() += (batch.col(j) - batch_mean_).array().square();
  batch_var_ /= static_cast<double>(n);

  absorb(mean_, var_, count_, batch_mean_, batch_var_, static_cast<double>(n));
}

void RunningMeanStd::merge(const RunningMeanStd& other) {
  POSA_REQUIRE(other.dim() == dim(), "RunningMeanStd::merge: the other accumulator has dimension " +
                                         str(other.dim()) + ", expected " + str(dim()));
  if (other.count_ > 0.0) absorb(mean_, var_, count_, other.mean_, other.var_, other.count_);
}

void RunningMeanStd::clear() {
  count_ = 0.0;
  mean_.setZero();
  var_.setOnes();
}

void RunningMeanStd::pack(double* out) const {
  const Index d = dim();
  out[0] = count_;
  Eigen::Map<VectorD>(out + 1, d) = mean_;
  Eigen::Map<VectorD>(out + 1 + d, d) = var_;
}

void RunningMeanStd::merge_packed(const double* packed) {
  const Index d = dim();
  const double count = packed[0];
  POSA_REQUIRE(std::isfinite(count) && count >= 0.0,
               "RunningMeanStd::merge_packed: invalid count " + std::to_string(count));
  if (count == 0.0) return;
  const Eigen::Map<const VectorD> mean(packed + 1, d), var(packed + 1 + d, d);
  absorb(mean_, var_, count_, mean, var, count);
}

void RunningMeanStd::save(io::ByteWriter& out) const {
  out.put<double>(count_);
  out.put_matrix(mean_);
  out.put_matrix(var_);
}

void RunningMeanStd::load(io::ByteReader& in) {
  const auto count = in.get<double>();
  POSA_REQUIRE(std::isfinite(count) && count >= 0.0,
               in.what() + ": running statistics have an invalid count " + std::to_string(count));
  VectorD mean = in.get_matrix<double>(dim(), 1, "running mean");
  VectorD var = in.get_matrix<double>(dim(), 1, "running variance");
  POSA_REQUIRE((var.array() >= 0.0).all(), in.what() + ": running variance has a negative entry");
  count_ = count;
  mean_ = std::move(mean);
  var_ = std::move(var);
}

// ---------------------------------------------------------------------------
// ObsNormalizer

ObsNormalizer::ObsNormalizer(Index dim, double clip, double epsilon)
    : stats_(dim), clip_(clip), epsilon_(epsilon) {
  POSA_REQUIRE(clip > 0.0, "ObsNormalizer: clip must be positive, got " + std::to_string(clip));
  POSA_REQUIRE(epsilon >= 0.0,
               "ObsNormalizer: epsilon must be non-negative, got " + std::to_string(epsilon));
}

void ObsNormalizer::normalize(const Eigen::Ref<const MatrixD>& obs, Matrix& out, bool update) {
  POSA_REQUIRE(obs.rows() == stats_.dim(), "ObsNormalizer: observations have " + str(obs.rows()) +
                                               " rows, expected the dimension " +
                                               str(stats_.dim()));
  if (update) stats_.update(obs);
  out.resize(obs.rows(), obs.cols());
  const VectorD& mean = stats_.mean();
  const VectorD& var = stats_.var();
  for (Index j = 0; j < obs.cols(); ++j)
    out.col(j) = ((obs.col(j) - mean).array() / (var.array() + epsilon_).sqrt())
                     .max(-clip_)
                     .min(clip_)
                     .cast<Scalar>()
                     .matrix();
}

void ObsNormalizer::save(io::ByteWriter& out) const {
  stats_.save(out);
}
void ObsNormalizer::load(io::ByteReader& in) {
  stats_.load(in);
}

// ---------------------------------------------------------------------------
// RewardScaler

RewardScaler::RewardScaler(Index num_envs, double gamma, double clip, double epsilon)
    : stats_(1), gamma_(gamma), clip_(clip), epsilon_(epsilon) {
  POSA_REQUIRE(num_envs >= 0, "RewardScaler: negative number of environments " + str(num_envs));
  POSA_REQUIRE(gamma >= 0.0 && gamma <= 1.0,
               "RewardScaler: gamma must lie in [0, 1], got " + std::to_string(gamma));
  POSA_REQUIRE(clip > 0.0, "RewardScaler: clip must be positive, got " + std::to_string(clip));
  POSA_REQUIRE(epsilon >= 0.0,
               "RewardScaler: epsilon must be non-negative, got " + std::to_string(epsilon));
  returns_ = VectorD::Zero(num_envs);
}

void RewardScaler::scale(const Eigen::Ref<const VectorD>& rewards,
                         const std::vector<std::uint8_t>& dones, Eigen::Ref<VectorD> scaled,
                         bool update, RunningMeanStd* pending) {
  const Index n = returns_.size();
  POSA_REQUIRE(rewards.size() == n, "RewardScaler: got " + str(rewards.size()) + " rewards for " +
                                        str(n) + " environments");
  POSA_REQUIRE(static_cast<Index>(dones.size()) == n,
               "RewardScaler: got " + str(static_cast<Index>(dones.size())) + " done flags for " +
                   str(n) + " environments");
  POSA_REQUIRE(scaled.size() == n, "RewardScaler: output has size " + str(scaled.size()) + " for " +
                                       str(n) + " environments");
  returns_ = returns_ * gamma_ + rewards;
  // All environments' returns as one batch of n one-dimensional samples.
  if (update) {
    const Eigen::Map<const MatrixD> batch(returns_.data(), 1, n);
    stats_.update(batch);
    if (pending != nullptr) pending->update(batch);
  }
  const double sd = std::sqrt(stats_.var()[0] + epsilon_);
  for (Index i = 0; i < n; ++i) {
    scaled[i] = std::clamp(rewards[i] / sd, -clip_, clip_);
    if (dones[static_cast<std::size_t>(i)] != 0) returns_[i] = 0.0;
  }
}

void RewardScaler::save(io::ByteWriter& out) const {
  stats_.save(out);
  out.put_matrix(returns_);
}

void RewardScaler::load(io::ByteReader& in) {
  RunningMeanStd stats(1);
  stats.load(in);
  VectorD returns = in.get_matrix<double>(returns_.size(), 1, "reward scaler returns");
  stats_ = std::move(stats);
  returns_ = std::move(returns);
}

}  // namespace posa::env
