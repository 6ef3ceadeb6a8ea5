#pragma once
// Gaussian policy pi(a|s) = N(mu(s), L L^T) with a mean network and a
// state-independent covariance factor L that follows an action Partition
// (docs/ESTIMATORS.md, "Notation"):
//   - L is lower triangular in the original dimension order and L_ij = 0
//     whenever i and j lie in different blocks, so Sigma is block-diagonal
//     and log pi(a|s) = sum_k log pi_k(a_{B_k}|s);
//   - `diag`: L diagonal; `block`: full lower triangle inside each block.
//
// The covariance is written as the m x m matrix C with C_ii = log L_ii,
// C_ij = L_ij for the free entries (i > j, same block, `block` only) and
// zero elsewhere. Parameters form one flat vector that holds only what is
// free:
//   [mean network | log L_ii (m) | free entries of L]
// with the free entries block by block (blocks in the partition's order),
// each block's strict lower triangle column by column in its dims' order.
// So there are m + sum_k |B_k| (|B_k| - 1) / 2 covariance parameters, not
// m^2: 3,000 instead of 10^6 at m = 1000 with blocks of 5, which the
// optimiser, the gradient's norm and every all-reduce would otherwise walk
// each minibatch. A partition change moves parameters: set_partition()
// says where each came from, for the optimiser's moments. Checkpoints keep
// C as an m x m matrix (cov_matrix(), full_layout()).
//
// The work on L does not build the m x m factor either (only factor()
// does): sampling, the whitening solve and the gradient run block by block
// on the rows of a batch taken in block order, with the blocks' factors
// packed, O(sum_k |B_k|^2) per sample (O(m) for `diag`). At m = 1000 with
// 200 blocks of 5 a triangular product or solve is 2,500 instead of
// 500,000 multiply-adds per sample.

#include <string>
#include <vector>

#include "posa/core/enum_names.hpp"
#include "posa/core/rng.hpp"
#include "posa/core/types.hpp"
#include "posa/nn/mlp.hpp"
#include "posa/nn/param_spans.hpp"
#include "posa/partition/partition.hpp"

namespace posa::policy {

enum class Covariance { kDiag, kBlock };
Covariance parse_covariance(const std::string& name);  // "diag" or "block"
const char* covariance_name(Covariance c);
std::span<const NamedValue<Covariance>> all_names(Covariance);

// One factor of a factored mean network: the action dims whose mean sees
// only the observation dims `obs` (the oracle ablation of a task that knows
// its blocks, docs/ESTIMATORS.md, "The factored policy").
struct MeanFactor {
  std::vector<int> obs;
  std::vector<int> act;
};

struct GaussianPolicyConfig {
  Index obs_dim = 0;
  Index act_dim = 0;
  std::vector<Index> hidden{64, 64};
  nn::Activation activation = nn::Activation::kTanh;
  Covariance covariance = Covariance::kDiag;
  double init_log_std = 0.0;
  double hidden_gain = 1.4142135623730951;  // sqrt(2)
  double output_gain = 0.01;
  // Empty: a dense mean network. Otherwise a partition of the action dims
  // into factors: every hidden layer's units are split into as many
  // contiguous groups (sizes differing by at most one; each layer needs at
  // least one unit per factor), group f's first-layer units see only
  // factors[f].obs (an observation dim in no factor reaches no mean), its
  // later units only group f of the layer before, and
  // the means of factors[f].act only group f of the last hidden layer. The
  // weights across factors are zero from init() on and their gradients are
  // zeroed by backward(), so they stay zero under any optimiser that keeps a
  // parameter with a zero gradient and zero moments where it is (Adam
  // without weight decay). Forward passes, checkpoints and the C export
  // are those of the dense network.
  std::vector<MeanFactor> mean_factors;
};

template <class T>
class GaussianPolicyT {
 public:
  using Mat = MatrixT<T>;
  using Vec = VectorT<T>;
  using RowVec = Eigen::Matrix<T, 1, Eigen::Dynamic>;

  // Per-batch intermediate results. One workspace per batch size in use
  // makes every call allocation-free after the first.
  struct Workspace {
    typename nn::MlpT<T>::Cache net;
    Mat mean;       // mu(s), act_dim x batch
    Mat z;          // L^{-1} (a - mu), from the last log_prob_blocks
    Mat weighted;   // scratch, act_dim x batch
    Mat grad_mean;  // dJ/dmu, act_dim x batch
    // L packed (sum_k |B_k|^2 values: block k's |B_k| x |B_k| lower
    // triangle, column-major, after block k-1's), or its diagonal (act_dim
    // values) for `diag`; written by every call that applies L.
    Vec packed;
    Mat rows;            // scratch, act_dim x batch, rows in block order
    Mat rows_out;        // scratch, act_dim x batch, rows in block order
    Mat z_rows;          // z with its rows in block order (`block`), for backward()
    Mat block_grad;      // scratch: one large block's dJ/dL_k
    Mat u_t, v_t;        // scratch, batch x act_dim: the two factors of dJ/dL, transposed
    Vec inv_diag;        // scratch, act_dim: 1 / L_ii in block order
    Vec block_constant;  // scratch, K: each block's log-density constant
    Vec block_upstream;  // scratch, K: each block's upstream gradient summed over the batch
  };

  // What backward() propagates: J = sum_{k,b} log_prob[k,b] * lp_k(a_b|s_b)
  //   + sum_b reparam[:,b] . (mu(s_b) + L xi_b) + entropy * H(pi).
  // Null members contribute nothing.
  struct Upstream {
    const Mat* log_prob = nullptr;  // K x batch; needs the preceding log_prob_blocks()
    const Mat* reparam = nullptr;   // act_dim x batch
    const Mat* xi = nullptr;        // act_dim x batch; required with reparam
    T entropy = T(0);
  };

  GaussianPolicyT(const GaussianPolicyConfig& config, Partition partition);

  [[nodiscard]] const GaussianPolicyConfig& config() const { return config_; }
  [[nodiscard]] Index obs_dim() const { return config_.obs_dim; }
  [[nodiscard]] Index act_dim() const { return config_.act_dim; }
  [[nodiscard]] const Partition& partition() const { return partition_; }
  [[nodiscard]] const nn::MlpT<T>& mean_network() const { return net_; }

  [[nodiscard]] Index num_params() const { return params_.size(); }
  Vec& params() { return params_; }
  [[nodiscard]] const Vec& params() const { return params_; }
  // The log L_ii of the flat parameters (act_dim values).
  Eigen::Map<Vec> log_std();
  [[nodiscard]] Eigen::Map<const Vec> log_std() const;
  // C (act_dim x act_dim): log L_ii on the diagonal, the free entries of L,
  // zero elsewhere.
  [[nodiscard]] Mat cov_matrix() const;
  // Sets the diagonal and the free entries of C from c (act_dim x
  // act_dim); c's other entries are not parameters and are not read.
  void set_cov_matrix(const Eigen::Ref<const Mat>& c);
  // The index in params() of C(i, j): the diagonal, a free entry, or -1.
  [[nodiscard]] Index param_index(Index i, Index j) const;
  // For each parameter of this policy its index in `other` (a policy of
  // the same mean network and act_dim), or -1 where other has no such
  // parameter (a covariance entry free here and not there).
  [[nodiscard]] std::vector<Index> param_map_to(const GaussianPolicyT& other) const;
  // A vector of num_params() values (the parameters, a gradient or an
  // optimiser moment) in the layout [mean network | C, m x m column-major]
  // with zero at C's non-free entries, and back (the non-free entries are
  // not read): the layout checkpoints keep.
  [[nodiscard]] Vec full_layout(const Eigen::Ref<const Vec>& compact) const;
  [[nodiscard]] Vec compact_layout(const Eigen::Ref<const Vec>& full) const;
  // Whether C(i, j) (i != j) is a free parameter under the current partition.
  [[nodiscard]] bool is_free(Index i, Index j) const {
    return config_.covariance == Covariance::kBlock && i > j &&
           partition_.same_block(static_cast<int>(i), static_cast<int>(j));
  }
  // 1 for each mean-network parameter a factored network keeps, 0 for the
  // weights across factors (empty for a dense network).
  [[nodiscard]] const Vec& mean_mask() const { return mean_mask_; }
  // The parameters that can be nonzero (nn/param_spans.hpp): all of them,
  // except a factored network's cut weights in its sparse layers. The
  // update zeroes, adds, clips and steps these alone.
  [[nodiscard]] nn::ParamSpans live_spans() const;

  // Orthogonal mean network (hidden_gain, output_gain), log L_ii = init_log_std,
  // off-diagonal entries zero. A factored network's weights are masked and
  // each row rescaled to the norm it had before the mask.
  void init(Rng& rng);

  // Changes the partition: entries of L that now cross blocks are dropped,
  // those in a block before and after are kept, the newly free ones start
  // at zero (docs/ESTIMATORS.md). With `moved`, (*moved)[p] is the index
  // before the change of the parameter now at p, or -1 for a new one.
  void set_partition(const Partition& partition, std::vector<Index>* moved = nullptr);

  // The factor L (act_dim x act_dim).
  [[nodiscard]] Mat factor() const;
  void factor(Mat& out) const;

  // mu(s) for observations obs (obs_dim x batch); stored in ws.mean.
  const Mat& mean(const Eigen::Ref<const Mat>& obs, Workspace& ws) const;

  // a = mu(s) + L xi with xi ~ N(0, I) drawn from rng column by column.
  void sample(const Eigen::Ref<const Mat>& obs, Rng& rng, Mat& action, Mat& xi,
              Workspace& ws) const;
  // The same, and each block's log-density of the drawn action into
  // log_probs (K x batch): since L^{-1} (a - mu) = xi, it is read off xi,
  // log pi_k = -sum_{i in B_k} log L_ii - |B_k| log(2 pi) / 2 - |xi_{B_k}|^2 / 2,
  // without the second pass through the mean network and the solve that
  // log_prob_blocks() makes (it agrees with it to rounding).
  void sample(const Eigen::Ref<const Mat>& obs, Rng& rng, Mat& action, Mat& xi, Mat& log_probs,
              Workspace& ws) const;
  // out += L xi (act_dim x batch each), block by block.
  void add_factor_times(const Eigen::Ref<const Mat>& xi, Mat& out, Workspace& ws) const;

  // Per-block log-densities, K x batch (row k: log pi_k(a_{B_k}|s)). Keeps
  // the intermediate results in ws for backward().
  void log_prob_blocks(const Eigen::Ref<const Mat>& obs, const Eigen::Ref<const Mat>& action,
                       Mat& out, Workspace& ws) const;
  // Joint log-density (1 x batch), the column sums of log_prob_blocks.
  void log_prob(const Eigen::Ref<const Mat>& obs, const Eigen::Ref<const Mat>& action, RowVec& out,
                Workspace& ws) const;

  // Differential entropy (state-independent).
  [[nodiscard]] T entropy() const;

  // Adds dJ/dparams (see Upstream) to grad (num_params() values). Uses the
  // forward results of the last mean()/log_prob_blocks() call on obs in ws.
  void backward(const Eigen::Ref<const Mat>& obs, Workspace& ws, const Upstream& up, T* grad) const;

  // KL(N(mean_old, L_old L_old^T) || N(mean_new, L_new L_new^T)) per column.
  static void kl(const Eigen::Ref<const Mat>& mean_old, const Eigen::Ref<const Mat>& factor_old,
                 const Eigen::Ref<const Mat>& mean_new, const Eigen::Ref<const Mat>& factor_new,
                 RowVec& out);

  void save(io::ByteWriter& out) const;
  // Loads what save() wrote: sizes must match; the partition is taken from the data.
  void load(io::ByteReader& in);

 private:
  void update_layout();
  // Index in params() of the free entry (i, j), i > j, of block k's L_k.
  [[nodiscard]] Index free_index(int k, Index i, Index j) const;
  // f(i, j, p) for each covariance parameter: C(i, j) is params()[p].
  template <class F>
  void for_each_cov_param(F&& f) const;
  void pack_factor(Vec& packed) const;
  // |B_k|, from the block order.
  [[nodiscard]] Index block_size(int k) const;
  // Rows of x (act_dim x batch) in block order into `rows`, and back.
  void gather_rows(const Eigen::Ref<const Mat>& x, Mat& rows) const;
  void scatter_rows(const Mat& rows, Eigen::Ref<Mat> x) const;
  // out (K x batch): log pi_k = -sum_{i in B_k} log L_ii - |B_k| log(2 pi) / 2
  // - |z_{B_k}|^2 / 2 of whitened residuals z (act_dim x batch, dim order).
  // `constants` (K) is scratch.
  void block_log_densities(const Mat& z, Mat& out, Vec& constants) const;
  // x = L^{-1} x or x = L^{-T} x with x's rows in block order (`block`).
  // inv_diag (act_dim) is scratch: 1 / L_ii in block order.
  void solve_rows(const Vec& packed, Mat& rows, bool transpose, Vec& inv_diag) const;
  // grad (num_params() values) += the covariance parameters' part of
  // dJ/dL = u v^T, with u and v act_dim x batch (rows in block order for
  // `block`, else in dim order).
  void add_factor_gradient(const Mat& u_rows, const Mat& v_rows, T* grad, Workspace& ws) const;

  GaussianPolicyConfig config_;
  Partition partition_;
  nn::MlpT<T> net_;
  Vec params_;
  Vec mean_mask_;  // see mean_mask()
  // The block order: order_[block_start_[k] + r] is dim r of block k, and
  // L_k starts at packed_start_[k] in a packed factor; block k's free
  // entries start at free_start_[k] in params().
  std::vector<int> order_;
  std::vector<Index> block_start_;
  std::vector<Index> packed_start_;
  std::vector<Index> free_start_;
  std::vector<Index> dim_pos_;  // dim_pos_[d]: d's position inside its block
};

using GaussianPolicy = GaussianPolicyT<Scalar>;

}  // namespace posa::policy
