#pragma once
// The shrink coefficients of the baselines (docs/ESTIMATORS.md, "Shrunk
// baselines"). Every baseline is linear in Q, so scaling block k's baseline
// b_k (and, for stein, block k's rows of dQ/da) by c_k is using the critic
// c_k Q for that block. c is the least-squares coefficient of the
// advantages on a predictor, clipped to [0, 1]:
//   c = Cov(x, Ahat) / Var(x)   (0 where Var(x) = 0)
// with x the critic's Q(s, a) for one c over every block (critic_shrink),
// or block k's baseline b_k for one c per block (critic_shrink_blocks):
// for the block's gradient term grad log pi_k (Ahat - c_k b_k) that is the
// c_k of least squared residual. Training fits c on a batch and uses it on
// the next one, so c never depends on the batch it is used with and the
// estimators stay unbiased.
//
// One c per block is kept per action dimension (c_i = c of i's block), so
// that it survives a change of the learned partition: a new block's c is
// the mean of its dims' c.

#include "posa/core/types.hpp"
#include "posa/estimator/action_value.hpp"
#include "posa/partition/partition.hpp"

namespace posa::estimator {

// Sums of the regressions of y (B) on each row of x (K x B), in columns
// 0..K-1 of sums (5 x at least K; columns beyond K untouched):
//   column k = [sum y, sum x_k, sum x_k y, sum x_k^2, B]
// Sums, so that a distributed run adds them over its ranks (the first 5 K
// values, contiguous) before the coefficients are taken.
void regression_sums(const Eigen::Ref<const Vector>& y, const Eigen::Ref<const Matrix>& x,
                     MatrixD& sums);

// The clipped coefficient of one column of regression sums.
double shrink_coefficient(const Eigen::Ref<const VectorD>& sums);

// Block k's c: the mean of dim_scale (act_dim) over its dims, into
// block_scale (at least K; the first K written).
void block_scales(const Partition& partition, const VectorD& dim_scale, VectorD& block_scale);

// Every dim of block k gets block_scale[k].
void spread_to_dims(const Partition& partition, const VectorD& block_scale, VectorD& dim_scale);

// baselines (K x B) row k times block_scale[k]; for stein also the rows of
// qgrad (act_dim x B) of block k's dims (qgrad may be null otherwise).
void scale_baselines(const Partition& partition, const VectorD& block_scale, Matrix& baselines,
                     Matrix* qgrad);

}  // namespace posa::estimator
