#include "posa/estimator/shrink.hpp"

#include <algorithm>

#include "posa/core/error.hpp"

namespace posa::estimator {

void regression_sums(const Eigen::Ref<const Vector>& y, const Eigen::Ref<const Matrix>& x,
                     MatrixD& sums) {
  POSA_REQUIRE(x.cols() == y.size() && sums.rows() == 5 && sums.cols() >= x.rows(),
               "shrink coefficients: predictors, targets and sums disagree in size");
  const auto a = y.cast<double>().array();
  const double sum_y = a.sum();
  for (Index k = 0; k < x.rows(); ++k) {
    const auto p = x.row(k).transpose().cast<double>().array();
    sums(0, k) = sum_y;
    sums(1, k) = p.sum();
    sums(2, k) = (a * p).sum();
    sums(3, k) = p.square().sum();
    sums(4, k) = static_cast<double>(y.size());
  }
}

double shrink_coefficient(const Eigen::Ref<const VectorD>& s) {
  POSA_REQUIRE(s.size() == 5, "shrink coefficients: regression sums have 5 entries");
  const double n = s[4];
  if (n <= 0) return 0.0;
  const double cov = s[2] / n - (s[0] / n) * (s[1] / n);
  const double var = s[3] / n - (s[1] / n) * (s[1] / n);
  return var > 0 ? std::clamp(cov / var, 0.0, 1.0) : 0.0;
}

void block_scales(const Partition& partition, const VectorD& dim_scale, VectorD& block_scale) {
  POSA_REQUIRE(
      dim_scale.size() == partition.num_dims() && block_scale.size() >= partition.num_blocks(),
      "shrink coefficients: the scales and the partition disagree in size");
  for (int k = 0; k < partition.num_blocks(); ++k) {
    double sum = 0.0;
    for (int d : partition.block(k)) sum += dim_scale[d];
    block_scale[k] = sum / static_cast<double>(partition.block(k).size());
  }
}

void spread_to_dims(const Partition& partition, const VectorD& block_scale, VectorD& dim_scale) {
  POSA_REQUIRE(
      dim_scale.size() == partition.num_dims() && block_scale.size() >= partition.num_blocks(),
      "shrink coefficients: the scales and the partition disagree in size");
  for (int k = 0; k < partition.num_blocks(); ++k)
    for (int d : partition.block(k)) dim_scale[d] = block_scale[k];
}

void scale_baselines(const Partition& partition, const VectorD& block_scale, Matrix& baselines,
                     Matrix* qgrad) {
  POSA_REQUIRE(
      baselines.rows() == partition.num_blocks() && block_scale.size() >= partition.num_blocks(),
      "shrink coefficients: the baselines and the partition disagree in size");
  for (int k = 0; k < partition.num_blocks(); ++k) {
    const auto c = static_cast<Scalar>(block_scale[k]);
    baselines.row(k) *= c;
    if (qgrad != nullptr)
      for (int d : partition.block(k)) qgrad->row(d) *= c;
  }
}

}  // namespace posa::estimator
