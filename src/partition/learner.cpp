#include "posa/partition/learner.hpp"

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

#include "posa/core/error.hpp"
#include "posa/core/number_text.hpp"

namespace posa::partition {
namespace {

constexpr const char* kStateTag = "posa-partition-learner";
constexpr std::uint32_t kStateVersion = 1;

std::vector<std::int32_t> labels_of(const Partition& p) {
  std::vector<std::int32_t> labels(static_cast<size_t>(p.num_dims()));
  for (int d = 0; d < p.num_dims(); ++d) labels[static_cast<size_t>(d)] = p.block_of(d);
  return labels;
}

Partition read_partition(io::ByteReader& in, int num_dims, const char* name) {
  const auto labels = in.get_array<std::int32_t>();
  POSA_REQUIRE(static_cast<int>(labels.size()) == num_dims,
               in.what() + ": the " + name + " partition covers " + std::to_string(labels.size()) +
                   " dims, expected " + std::to_string(num_dims));
  return Partition::from_labels(std::vector<int>(labels.begin(), labels.end()));
}

LearnerConfig checked(const LearnerConfig& config, int num_dims) {
  check_config(config, num_dims);
  return config;
}

}  // namespace

void check_config(const LearnerConfig& c, int num_dims) {
  POSA_REQUIRE(num_dims >= 1, "partition learner: the number of dims must be at least 1, got " +
                                  std::to_string(num_dims));
  POSA_REQUIRE(c.subspaces >= 0 && c.subspaces <= num_dims,
               "partition learner: subspaces must lie in 0.." + std::to_string(num_dims) +
                   " (0 = auto), got " + std::to_string(c.subspaces));
  POSA_REQUIRE(std::isfinite(c.tau) && c.tau >= 0.0,
               "partition learner: tau must be a finite number >= 0, got " + number_text(c.tau));
  POSA_REQUIRE(c.smoothing >= 0.0 && c.smoothing < 1.0,
               "partition learner: smoothing must lie in [0, 1), got " + number_text(c.smoothing));
  POSA_REQUIRE(c.warmup >= 0,
               "partition learner: warmup must be >= 0, got " + std::to_string(c.warmup));
  POSA_REQUIRE(c.patience >= 1,
               "partition learner: patience must be >= 1, got " + std::to_string(c.patience));
  // A method outside the enum (a cast from a bad integer) would only fail
  // at the first split; name it here.
  const std::string name = split_method_name(c.method);
  POSA_REQUIRE(name != "unknown", "partition learner: unknown split method " +
                                      std::to_string(static_cast<int>(c.method)));
  const std::string rule = auto_k_rule_name(c.auto_rule);
  POSA_REQUIRE(rule != "unknown", "partition learner: unknown auto-K rule " +
                                      std::to_string(static_cast<int>(c.auto_rule)));
}

PartitionLearner::PartitionLearner(int num_dims, LearnerConfig config)
    : num_dims_(num_dims),
      config_(checked(config, num_dims)),
      current_(Partition::single_block(num_dims)),
      candidate_(Partition::single_block(num_dims)) {
  smoothed_ = MatrixD::Zero(num_dims, num_dims);
}

const Partition& PartitionLearner::update(const MatrixD& h) {
  POSA_REQUIRE(h.rows() == num_dims_ && h.cols() == num_dims_,
               "partition learner: the Hessian statistic is " + std::to_string(h.rows()) + "x" +
                   std::to_string(h.cols()) + ", expected " + std::to_string(num_dims_) + "x" +
                   std::to_string(num_dims_));
  check_weights(h, "partition learner: the Hessian statistic");
  // Into memory kept from the last update: at m = 1000 a fresh 8 MB
  // matrix is a page fault per 4 KB.
  symmetric_part(h, symmetric_);
  const double alpha = config_.smoothing;
  smoothed_ = alpha * smoothed_ + (1.0 - alpha) * symmetric_;
  ++updates_;
  if (updates_ <= config_.warmup) return current_;

  candidate_ = config_.subspaces > 0
                   ? split(smoothed_, config_.subspaces, config_.method)
                   : auto_split(smoothed_, config_.tau, config_.auto_rule, config_.method, scratch_)
                         .partition;
  if (updates_ == config_.warmup + 1 || candidate_ == current_) {
    // The warm-up's K = 1 is no learned choice to defend: the first split
    // is taken at once.
    current_ = candidate_;
    streak_ = 0;
    return current_;
  }
  // The count is of updates that disagree with the current partition, not
  // of updates that agree with one another: near a tie the split can
  // alternate between several partitions, none of which would ever be
  // confirmed, and a stale partition would be kept for good.
  if (++streak_ >= config_.patience) {
    current_ = candidate_;
    streak_ = 0;
  }
  return current_;
}

void PartitionLearner::save(io::ByteWriter& out) const {
  out.put_string(kStateTag);
  out.put<std::uint32_t>(kStateVersion);
  out.put<std::int32_t>(num_dims_);
  out.put<std::int32_t>(updates_);
  out.put<std::int32_t>(streak_);
  out.put_matrix(smoothed_);
  const auto current = labels_of(current_);
  const auto candidate = labels_of(candidate_);
  out.put_array(current.data(), current.size());
  out.put_array(candidate.data(), candidate.size());
}

void PartitionLearner::load(io::ByteReader& in) {
  const std::string tag = in.get_string();
  POSA_REQUIRE(tag == kStateTag, in.what() + " does not hold a partition learner's state");
  const auto version = in.get<std::uint32_t>();
  POSA_REQUIRE(version == kStateVersion,
               in.what() + ": partition learner state version " + std::to_string(version) +
                   " is not supported (expected " + std::to_string(kStateVersion) + ")");
  const auto dims = in.get<std::int32_t>();
  POSA_REQUIRE(dims == num_dims_, in.what() + ": the partition learner was saved for " +
                                      std::to_string(dims) + " dims, this one has " +
                                      std::to_string(num_dims_));
  const auto updates = in.get<std::int32_t>();
  const auto streak = in.get<std::int32_t>();
  POSA_REQUIRE(updates >= 0 && streak >= 0 && streak <= updates,
               in.what() + ": the partition learner state is corrupted (updates " +
                   std::to_string(updates) + ", streak " + std::to_string(streak) + ")");
  MatrixD smoothed = in.get_matrix<double>(num_dims_, num_dims_, "smoothed Hessian statistic");
  check_weights(smoothed, in.what() + ": the smoothed Hessian statistic");
  Partition current = read_partition(in, num_dims_, "current");
  Partition candidate = read_partition(in, num_dims_, "candidate");
  smoothed_ = std::move(smoothed);
  updates_ = updates;
  streak_ = streak;
  current_ = std::move(current);
  candidate_ = std::move(candidate);
}

}  // namespace posa::partition
