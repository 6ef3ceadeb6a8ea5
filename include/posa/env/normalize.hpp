#pragma once
// Running statistics for observation normalisation and reward scaling, the
// two wrappers PPO on MuJoCo relies on (as in the common PPO
// implementations: clip 10, epsilon 1e-8). Both work on batches of the
// VecEnv layout (features x environments) and carry their state in
// checkpoints.

#include <cstdint>
#include <vector>

#include "posa/core/types.hpp"

namespace posa::io {
class ByteWriter;
class ByteReader;
}  // namespace posa::io

namespace posa::env {

// Mean and variance of a stream of vectors, updated a batch at a time and
// mergeable exactly (Chan, Golub & LeVeque 1979), so that statistics
// gathered by several workers combine into the statistics of all the data.
// There is no prior pseudo-count: the statistics are exactly those of the
// columns seen. Before any data (count() == 0) mean() is 0 and var() is 1,
// so that normalising with an empty accumulator is the identity (up to eps).
class RunningMeanStd {
 public:
  explicit RunningMeanStd(Index dim = 0);

  // Adds the columns of `batch` (dim x n; n == 0 is a no-op). Allocates
  // nothing. A wrong number of rows is an Error.
  void update(const Eigen::Ref<const MatrixD>& batch);
  // Adds another accumulator's data (same dim, else an Error).
  void merge(const RunningMeanStd& other);
  // Forgets all data (count 0, mean 0, var 1).
  void clear();

  // The statistics as 1 + 2 dim() numbers (count, mean, var), the form in
  // which workers exchange them, and merge() of such a packed accumulator.
  [[nodiscard]] Index packed_size() const { return 1 + 2 * dim(); }
  void pack(double* out) const;
  void merge_packed(const double* packed);

  [[nodiscard]] Index dim() const { return mean_.size(); }
  [[nodiscard]] double count() const { return count_; }
  [[nodiscard]] const VectorD& mean() const { return mean_; }
  [[nodiscard]] const VectorD& var() const { return var_; }  // population variance

  void save(io::ByteWriter& out) const;
  // Errors (leaving this unchanged) unless the stored dim equals dim().
  void load(io::ByteReader& in);

 private:
  VectorD mean_, var_;
  double count_ = 0.0;
  VectorD batch_mean_, batch_var_;  // scratch, so update() allocates nothing per call
};

// obs -> clip((obs - mean) / sqrt(var + eps), -clip, clip), with the
// statistics updated from each batch before it is normalised (when
// training) or frozen (evaluation).
class ObsNormalizer {
 public:
  explicit ObsNormalizer(Index dim = 0, double clip = 10.0, double epsilon = 1e-8);

  // Normalises `obs` (dim x n) into `out` (float, for the networks), which is
  // resized to dim x n (no allocation when it already has that shape). With
  // `update`, the statistics first absorb `obs`.
  void normalize(const Eigen::Ref<const MatrixD>& obs, Matrix& out, bool update);

  [[nodiscard]] RunningMeanStd& stats() { return stats_; }
  [[nodiscard]] const RunningMeanStd& stats() const { return stats_; }
  [[nodiscard]] double clip() const { return clip_; }
  [[nodiscard]] double epsilon() const { return epsilon_; }
  void save(io::ByteWriter& out) const;
  void load(io::ByteReader& in);

 private:
  RunningMeanStd stats_;
  double clip_, epsilon_;
};

// Scales rewards by the running standard deviation of the discounted
// return of each environment: ret = ret * gamma + r; reward / sqrt(var(ret)
// + eps), clipped to [-clip, clip]. The return of an environment restarts
// at zero after its episode ends.
class RewardScaler {
 public:
  RewardScaler(Index num_envs = 0, double gamma = 0.99, double clip = 10.0, double epsilon = 1e-8);

  // rewards and dones are per environment; writes the scaled rewards.
  // With `update`, the returns also go into `pending` when it is given (the
  // data a worker has not yet shared with the others).
  void scale(const Eigen::Ref<const VectorD>& rewards, const std::vector<std::uint8_t>& dones,
             Eigen::Ref<VectorD> scaled, bool update = true, RunningMeanStd* pending = nullptr);

  [[nodiscard]] RunningMeanStd& stats() { return stats_; }
  [[nodiscard]] const RunningMeanStd& stats() const { return stats_; }
  [[nodiscard]] const VectorD& returns() const { return returns_; }
  void save(io::ByteWriter& out) const;
  void load(io::ByteReader& in);

 private:
  RunningMeanStd stats_;
  VectorD returns_;
  double gamma_, clip_, epsilon_;
};

}  // namespace posa::env
