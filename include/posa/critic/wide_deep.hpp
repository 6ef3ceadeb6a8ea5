#pragma once
// The wide & deep advantage critic of docs/ESTIMATORS.md:
//   Q(s, a) = beta_1 A_wide(s, a) + beta_2 A_deep(s, a)
//   A_wide  = w0(s) + w1(s)^T a + 1/2 sum_i d_i(s) a_i^2 + sum_{i<j} (V(s) V(s)^T)_ij a_i a_j
//   A_deep  = an MLP on [s, a]
// w0, w1, d and the factorization-machine factor V (m x n_fm) are heads of
// one state network. The off-diagonal part of beta_1 V V^T is the critic's
// action Hessian (the deep part's is left out on purpose: it is noisy), which
// the partition learner turns into blocks.
//
// Like nn::Mlp this is an architecture only: every operation takes a flat
// parameter block of num_params() values, laid out as
//   [state network | deep network | beta_1, beta_2]
// with the state network's output rows ordered [w0 | w1 (m) | d (m) | V (m x n_fm, column-major)].

#include <Eigen/Eigenvalues>
#include <array>
#include <functional>
#include <vector>

#include "posa/core/rng.hpp"
#include "posa/core/thread_pool.hpp"
#include "posa/core/types.hpp"
#include "posa/dist/communicator.hpp"
#include "posa/nn/adam.hpp"
#include "posa/nn/mlp.hpp"

namespace posa::io {
class ByteWriter;
class ByteReader;
}  // namespace posa::io

namespace posa::critic {

struct WideDeepConfig {
  Index obs_dim = 0;
  Index act_dim = 0;
  std::vector<Index> state_hidden{64, 64};
  std::vector<Index> deep_hidden{64, 64};
  Index n_fm = 4;  // latent size of the factorization machine
  nn::Activation activation = nn::Activation::kTanh;
};

template <class T>
class WideDeepCriticT {
 public:
  using Mat = MatrixT<T>;
  using Vec = VectorT<T>;
  using RowVec = Eigen::Matrix<T, 1, Eigen::Dynamic>;

  // block_mean_values' scratch for one chunk of columns of the deep net.
  struct ChunkScratch {
    Vec vta, sq;    // one sample's V^T a and sum_i (V_if a_i)^2 under one block, n_fm
    Mat block_pre;  // one block's first pre-activation, deep_hidden[0] x kBlockValueChunk
    typename nn::MlpT<T>::Cache net;
  };

  // Intermediate results of one forward pass. Reusing a Cache for batches
  // of one size allocates nothing after the first call.
  struct Cache {
    typename nn::MlpT<T>::Cache state_net, deep_net;
    Mat deep_input;  // [s; a], (obs_dim + act_dim) x batch
    Mat vta;         // V(s)^T a per sample, n_fm x batch
    RowVec wide, deep, q;
    Mat heads_grad, deep_grad, deep_input_grad;  // scratch for backward
    RowVec wide_scale;                           // beta_1 grad_q, scratch for backward
    RowVec ones;                                 // grad_q of action_gradient
    Vec deep_param_scratch;  // the deep net's unwanted parameter gradient when none is asked for
    // block_mean_values' scratch: the batch's own terms, then one block's.
    Mat deep_pre;             // the deep net's first pre-activation, deep_hidden[0] x batch
    Mat block_change;         // mean - act, act_dim x batch
    Mat vta_sq;               // sum_i (V_if a_i)^2 per sample, n_fm x batch
    RowVec linear, diagonal;  // w1^T a and 1/2 sum_i d_i a_i^2
    std::vector<ChunkScratch> chunk_scratch;  // one per chunk of kBlockValueChunk columns
  };

  explicit WideDeepCriticT(const WideDeepConfig& config);

  [[nodiscard]] const WideDeepConfig& config() const { return config_; }
  [[nodiscard]] Index obs_dim() const { return config_.obs_dim; }
  [[nodiscard]] Index act_dim() const { return config_.act_dim; }
  [[nodiscard]] Index n_fm() const { return config_.n_fm; }
  [[nodiscard]] Index num_params() const;

  // Orthogonal hidden layers (gain sqrt 2), small output layers, beta = (-1, 1)
  // (the wide part starts concave in the action; see the source).
  void init(T* params, Rng& rng) const;

  // Q for obs (obs_dim x batch) and act (act_dim x batch); 1 x batch,
  // valid until the next forward with this cache.
  const RowVec& forward(const T* params, const Eigen::Ref<const Mat>& obs,
                        const Eigen::Ref<const Mat>& act, Cache& cache) const;

  // Backward pass for the forward pass recorded in cache (same obs, act).
  // grad_q = dLoss/dQ (1 x batch). Parameter gradients are ADDED to
  // grad_params (may be null); grad_action (may be null) receives dLoss/da.
  void backward(const T* params, const Eigen::Ref<const Mat>& obs, const Eigen::Ref<const Mat>& act,
                Cache& cache, const Eigen::Ref<const RowVec>& grad_q, T* grad_params,
                Mat* grad_action) const;

  // dQ/da at each column (act_dim x batch): a forward and an input-gradient pass.
  void action_gradient(const T* params, const Eigen::Ref<const Mat>& obs,
                       const Eigen::Ref<const Mat>& act, Cache& cache, Mat& grad_action) const;

  // Q(s, a') for every block B_j of `blocks` (K x batch, row j), a' = a
  // with the dims of B_j set to mean's: the Rao-Blackwell baselines. The
  // state network runs once; the wide part and the factorization machine
  // change in closed form with a block's dims, and the deep net's first
  // layer by its columns for those dims, so only the deep net's upper
  // layers run once per block: O(m (h + n_fm) + K h^2) per sample instead
  // of K forward passes. The deep net's passes run on `pool` (null: on the
  // calling thread), a chunk of columns a task; the result does not depend
  // on the pool.
  void block_mean_values(const T* params, const Eigen::Ref<const Mat>& obs,
                         const Eigen::Ref<const Mat>& act, const Eigen::Ref<const Mat>& mean,
                         const std::vector<std::vector<int>>& blocks, Cache& cache, Mat& out,
                         ThreadPool* pool = nullptr) const;
  // beta_1 V(s) V(s)^T for column b of the last forward in cache (act_dim x act_dim):
  // the wide part's off-diagonal action Hessian at that state.
  void interaction(const T* params, const Cache& cache, Index b, Mat& out) const;
  // accumulate_interaction's scratch, in double; reused, it allocates
  // nothing after the first call. h is the state network's last hidden
  // width (obs_dim without hidden layers).
  struct InteractionScratch {
    MatrixD features;                              // [x(s); 1] per sample, (h + 1) x batch
    MatrixD gram;                                  // G, (h + 1) x (h + 1)
    Eigen::SelfAdjointEigenSolver<MatrixD> eigen;  // G = Q diag(lambda) Q^T
    MatrixD root;                                  // C = Q diag(sqrt(max(lambda, 0)))
    MatrixD factor;                                // one factor's [W_f b_f], act_dim x (h + 1)
    MatrixD stacked;                               // U = [U_1 ... U_n_fm], act_dim x n_fm (h + 1)
  };
  // Adds sum over the batch of the last forward of beta_1 V(s) V(s)^T to
  // sum (act_dim x act_dim, symmetric, in double), obs the batch of that
  // forward. V(s) is linear in the state network's last hidden layer x(s):
  // column f of V(s) is W_f x(s) + b_f, rows of its output layer. So with
  // G = sum_s [x(s); 1] [x(s); 1]^T = C C^T,
  //   sum_s V(s) V(s)^T = sum_f [W_f b_f] G [W_f b_f]^T = U U^T,
  //   U_f = [W_f b_f] C,
  // one symmetric rank-(n_fm (h + 1)) update whatever the batch:
  // O(batch h^2 + m^2 n_fm h / 2) multiply-adds in double. It replaced
  // rank updates of the stacked V(s) (rank n_fm batch, 16,384 for 2048
  // samples at n_fm = 8): at m = 1000, h = 64 the statistic of 2048
  // samples, the critic's forward pass included, went from 234 ms to
  // 78 ms on one thread, at m = 400 from 51 ms to 23 ms
  // (BM_ScaleHessianStatistic, steady state).
  void accumulate_interaction(const T* params, const Eigen::Ref<const Mat>& obs, const Cache& cache,
                              MatrixD& sum, InteractionScratch& scratch) const;

  // Adds sum over the batch of the last forward of |offdiag(V(s) V(s)^T)|
  // to sum (act_dim x act_dim, diagonal left untouched): the Hessian
  // statistic that partition learning aggregates.
  void accumulate_abs_interaction(const Cache& cache, MatrixD& sum) const;

  // Architecture and parameters; load() checks that the architecture matches.
  void save(io::ByteWriter& out, const T* params) const;
  void load(io::ByteReader& in, T* params) const;

  [[nodiscard]] const nn::MlpT<T>& state_network() const { return state_net_; }
  [[nodiscard]] const nn::MlpT<T>& deep_network() const { return deep_net_; }

  // Columns of one pass of block_mean_values' deep net: wide enough for
  // matrix-product speed, small enough that a block's pre-activation
  // (deep_hidden[0] x 256) stays in the cache.
  static constexpr Index kBlockValueChunk = 256;

 private:
  // block_mean_values' terms of the batch's own actions (cache.linear,
  // diagonal, vta, vta_sq), from the state network's heads of the batch.
  void batch_wide_terms(const Mat& heads, const Eigen::Ref<const Mat>& act, Cache& cache) const;
  // block_mean_values' wide part (beta_1 A_wide) into out (K x batch) for
  // the w columns from c0.
  void block_wide_values(const T* params, const Mat& heads, const Eigen::Ref<const Mat>& act,
                         const Eigen::Ref<const Mat>& mean,
                         const std::vector<std::vector<int>>& blocks, const Cache& cache,
                         ChunkScratch& scratch, Index c0, Index w, Mat& out) const;
  // block_mean_values' deep part (beta_2 A_deep, added to out) for the w
  // columns from c0, from the pre-activations in cache.
  void block_deep_values(const T* params, const std::vector<std::vector<int>>& blocks,
                         const Cache& cache, ChunkScratch& scratch, Index c0, Index w,
                         Mat& out) const;

  WideDeepConfig config_;
  nn::MlpT<T> state_net_;
  nn::MlpT<T> deep_net_;
};

using WideDeepCritic = WideDeepCriticT<Scalar>;

// Regression of the critic on (s, a, target) by minibatch MSE with Adam;
// the Adam's weight decay is the L2 decay. Buffers sized once per batch size.
struct CriticFitConfig {
  int epochs = 5;
  int minibatches = 32;
  double learning_rate = 1e-3;
  double max_grad_norm = 10.0;  // <= 0: no clipping
};

struct CriticFitResult {
  double loss = 0.0;         // training MSE over the last kept epoch's minibatches
  int epochs = 0;            // epochs whose parameters were kept
  double holdout_mse = 0.0;  // held-out MSE at the kept parameters
};

class CriticFitter {
 public:
  CriticFitter(const WideDeepCritic& critic, CriticFitConfig config);
  CriticFitter(const CriticFitter&) = delete;  // the shard job holds `this`
  CriticFitter& operator=(const CriticFitter&) = delete;

  // Runs the two halves of every minibatch on this pool (null: in turn on
  // the calling thread). Each minibatch is always cut into the same two
  // halves and their gradients summed in the same order, so the result
  // does not depend on the pool or its thread count.
  void use_pool(ThreadPool* pool) { pool_ = pool; }
  // Averages every minibatch gradient over the ranks of `comm` (null or one
  // rank: no averaging), so that all ranks take the same Adam steps; each
  // rank fits on its own data.
  void use_communicator(dist::Communicator* comm) { comm_ = comm; }

  // Fits params on obs (obs_dim x B), act (act_dim x B), target (B), with
  // the minibatch order drawn from rng. Returns the mean squared error over
  // the last epoch's minibatches (before each step).
  double fit(Vector& params, nn::Adam& adam, const Eigen::Ref<const Matrix>& obs,
             const Eigen::Ref<const Matrix>& act, const Eigen::Ref<const Vector>& target, Rng& rng);

  // The same fit with early stopping: after every epoch the critic's mean
  // squared error on the held-out samples (hold_*) is measured, the fit
  // stops at the first epoch that does not improve on the best so far, and
  // params are left at the best (which may be those it started from).
  // A critic fitted on a few noisy batches memorises them long before its
  // epochs run out; the held-out error sees that where the training loss
  // cannot. In a distributed run the held-out error is that of all ranks'
  // samples, so every rank stops at the same epoch.
  CriticFitResult fit_early_stopping(Vector& params, nn::Adam& adam,
                                     const Eigen::Ref<const Matrix>& obs,
                                     const Eigen::Ref<const Matrix>& act,
                                     const Eigen::Ref<const Vector>& target,
                                     const Eigen::Ref<const Matrix>& hold_obs,
                                     const Eigen::Ref<const Matrix>& hold_act,
                                     const Eigen::Ref<const Vector>& hold_target, Rng& rng);

  // Mean squared error of the critic on a batch (no update).
  double mse(const Vector& params, const Eigen::Ref<const Matrix>& obs,
             const Eigen::Ref<const Matrix>& act, const Eigen::Ref<const Vector>& target);

 private:
  static constexpr int kShards = 2;
  struct Shard {
    WideDeepCritic::Cache cache;
    Matrix obs, act;
    Eigen::Matrix<Scalar, 1, Eigen::Dynamic> target, grad_q;
    Vector grad;
    Index begin = 0;      // first column of the minibatch
    double sq_sum = 0.0;  // sum of squared errors
  };
  // Gathers shard s's columns of minibatch current_k_ and computes its
  // squared errors and gradient.
  void run_shard(int s);
  // Runs both shards of minibatch k (on the pool, if any); their summed
  // squared errors.
  double run_shards(int k);
  // Sizes the shards for minibatches of batch / minibatches and shuffles
  // nothing yet; run_epoch then draws the order and takes the steps.
  void begin_fit(const Vector& params, const Eigen::Ref<const Matrix>& obs,
                 const Eigen::Ref<const Matrix>& act, const Eigen::Ref<const Vector>& target);
  double run_epoch(Vector& params, nn::Adam& adam, Rng& rng);  // mean minibatch MSE
  double mean_minibatch_mse(const Vector& params);             // the same, without steps
  void end_fit(const Vector& params, double loss);
  // Held-out MSE over all ranks.
  double holdout_mse(const Vector& params, const Eigen::Ref<const Matrix>& obs,
                     const Eigen::Ref<const Matrix>& act, const Eigen::Ref<const Vector>& target);

  const WideDeepCritic& critic_;
  CriticFitConfig config_;
  ThreadPool* pool_ = nullptr;
  dist::Communicator* comm_ = nullptr;
  std::array<Shard, kShards> shards_;
  std::function<void(int)> shard_job_;
  // The fit in progress, read by run_shard.
  const Scalar* params_ = nullptr;
  const Eigen::Ref<const Matrix>* obs_ = nullptr;
  const Eigen::Ref<const Matrix>* act_ = nullptr;
  const Eigen::Ref<const Vector>* target_ = nullptr;
  Index current_k_ = 0, mb_ = 0;
  bool forward_only_ = false;
  Scalar grad_scale_ = 0;
  WideDeepCritic::Cache eval_cache_;  // mse() on whole batches leaves the minibatch buffers alone
  WideDeepCritic::Cache holdout_cache_;
  Vector grad_;
  Vector best_params_;  // early stopping's best so far
  std::vector<Index> perm_;
};

}  // namespace posa::critic
