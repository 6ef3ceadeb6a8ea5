#include "posa/policy/gaussian_policy.hpp"

#include <cmath>
#include <numbers>

#include "posa/core/error.hpp"
#include "posa/io/bytes.hpp"

namespace posa::policy {
namespace {

constexpr double kLog2Pi = 1.8378770664093453;  // log(2 pi)

// Blocks of at most this many dims take the loops below instead of Eigen's
// triangular kernels, which pack and block their operands whatever the
// size: asdg's partitions at 1,000 dims have hundreds of blocks of 1 to 5
// dims, and with a kernel call per block its inference on PointMass-n500
// took 331-347 ms an iteration against ppo's 112-118 (docs/RESULTS.md).
constexpr Index kSmallBlock = 16;

// For a small lower-triangular l (n x n, column-major) and one column's n
// values at x. The callers run these column by column over all the small
// blocks: block by block over the columns, each block's values would be
// read at a stride of act_dim floats (4 KB at 1,000 dims, so that every
// read falls in the same set of the L1 cache).
// y = l x (y and x distinct).
template <class T>
void small_lower_times(const T* l, Index n, const T* x, T* y) {
  for (Index i = 0; i < n; ++i) {
    T acc = T(0);
    for (Index k = 0; k <= i; ++k) acc += l[k * n + i] * x[k];
    y[i] = acc;
  }
}

// x = l^{-1} x, by forward substitution, with inv the n values 1 / l_ii
// (a division per value would cost more than the rest of a small block's
// solve).
template <class T>
void small_lower_solve(const T* l, const T* inv, Index n, T* x) {
  for (Index i = 0; i < n; ++i) {
    T s = x[i];
    for (Index k = 0; k < i; ++k) s -= l[k * n + i] * x[k];
    x[i] = s * inv[i];
  }
}

// x = l^{-T} x, by back substitution.
template <class T>
void small_lower_transpose_solve(const T* l, const T* inv, Index n, T* x) {
  for (Index i = n - 1; i >= 0; --i) {
    T s = x[i];
    for (Index k = i + 1; k < n; ++k) s -= l[i * n + k] * x[k];
    x[i] = s * inv[i];
  }
}

// The group (0 .. groups-1) of unit u of a layer of n units split into
// `groups` contiguous groups whose sizes differ by at most one.
Index unit_group(Index u, Index n, Index groups) {
  return u * groups / n;  // group f starts at unit ceil(f n / groups)
}

// The 0/1 mask of a factored mean network's parameters (layout of
// nn::MlpT: per layer the out x in weight, column-major, then the bias).
template <class T>
VectorT<T> factored_mask(const nn::MlpT<T>& net, const std::vector<MeanFactor>& factors,
                         Index obs_dim, Index act_dim) {
  const auto groups = static_cast<Index>(factors.size());
  std::vector<Index> obs_group(static_cast<std::size_t>(obs_dim), -1);
  std::vector<Index> act_group(static_cast<std::size_t>(act_dim), -1);
  for (Index f = 0; f < groups; ++f) {
    for (int o : factors[static_cast<std::size_t>(f)].obs) {
      POSA_REQUIRE(o >= 0 && o < obs_dim, "factored policy: observation dim " + std::to_string(o) +
                                              " is outside 0.." + std::to_string(obs_dim - 1));
      obs_group[static_cast<std::size_t>(o)] = f;
    }
    for (int a : factors[static_cast<std::size_t>(f)].act) {
      POSA_REQUIRE(a >= 0 && a < act_dim && act_group[static_cast<std::size_t>(a)] < 0,
                   "factored policy: action dim " + std::to_string(a) +
                       " is outside the action or in two factors");
      act_group[static_cast<std::size_t>(a)] = f;
    }
  }
  for (Index a = 0; a < act_dim; ++a)
    POSA_REQUIRE(act_group[static_cast<std::size_t>(a)] >= 0,
                 "factored policy: action dim " + std::to_string(a) + " is in no factor");
  const auto& sizes = net.layer_sizes();
  for (Index l = 1; l + 1 < static_cast<Index>(sizes.size()); ++l)
    POSA_REQUIRE(sizes[static_cast<std::size_t>(l)] >= groups,
                 "factored policy: hidden layer " + std::to_string(l) + " has " +
                     std::to_string(sizes[static_cast<std::size_t>(l)]) + " units for " +
                     std::to_string(groups) + " factors (needs at least one per factor)");
  VectorT<T> mask = VectorT<T>::Ones(net.num_params());
  for (Index l = 0; l < net.num_layers(); ++l) {
    auto w = net.weight(mask.data(), l);
    const bool first = l == 0, last = l + 1 == net.num_layers();
    for (Index j = 0; j < w.cols(); ++j) {
      const Index from =
          first ? obs_group[static_cast<std::size_t>(j)] : unit_group(j, w.cols(), groups);
      for (Index i = 0; i < w.rows(); ++i) {
        const Index to =
            last ? act_group[static_cast<std::size_t>(i)] : unit_group(i, w.rows(), groups);
        if (from != to) w(i, j) = T(0);
      }
    }
  }
  return mask;
}

// params *= mask over the mean network, each weight row scaled back to the
// Euclidean norm it had before (so the masked orthogonal init keeps its
// gains); a row the mask empties stays zero.
template <class T>
void mask_preserving_row_norms(const nn::MlpT<T>& net, const VectorT<T>& mask, T* params) {
  for (Index l = 0; l < net.num_layers(); ++l) {
    auto w = net.weight(params, l);
    const auto m = net.weight(mask.data(), l);
    for (Index i = 0; i < w.rows(); ++i) {
      const T before = w.row(i).norm();
      w.row(i) = w.row(i).cwiseProduct(m.row(i));
      const T after = w.row(i).norm();
      if (after > T(0)) w.row(i) *= before / after;
    }
  }
}

}  // namespace

constexpr NamedValue<Covariance> kCovariances[] = {{Covariance::kDiag, "diag"},
                                                   {Covariance::kBlock, "block"}};
POSA_DEFINE_ENUM_NAMES(Covariance, kCovariances, "covariance", parse_covariance, covariance_name)

template <class T>
GaussianPolicyT<T>::GaussianPolicyT(const GaussianPolicyConfig& config, Partition partition)
    : config_(config),
      partition_(std::move(partition)),
      net_(config.obs_dim, config.hidden, config.act_dim, config.activation) {
  POSA_REQUIRE(partition_.num_dims() == config.act_dim,
               "policy partition covers " + std::to_string(partition_.num_dims()) +
                   " dims but the action has " + std::to_string(config.act_dim));
  update_layout();
  params_ = Vec::Zero(free_start_.back());
  if (!config.mean_factors.empty()) {
    mean_mask_ = factored_mask<T>(net_, config.mean_factors, config.obs_dim, config.act_dim);
    net_.use_mask(mean_mask_);
  }
}

template <class T>
Eigen::Map<typename GaussianPolicyT<T>::Vec> GaussianPolicyT<T>::log_std() {
  return {params_.data() + net_.num_params(), act_dim()};
}

template <class T>
Eigen::Map<const typename GaussianPolicyT<T>::Vec> GaussianPolicyT<T>::log_std() const {
  return {params_.data() + net_.num_params(), act_dim()};
}

template <class T>
void GaussianPolicyT<T>::update_layout() {
  const bool block = config_.covariance == Covariance::kBlock;
  order_.clear();
  block_start_.assign(1, 0);
  packed_start_.assign(1, 0);
  free_start_.assign(1, net_.num_params() + act_dim());
  dim_pos_.assign(static_cast<size_t>(act_dim()), 0);
  for (const auto& dims : partition_.blocks()) {
    const auto n = static_cast<Index>(dims.size());
    order_.insert(order_.end(), dims.begin(), dims.end());
    block_start_.push_back(block_start_.back() + n);
    packed_start_.push_back(packed_start_.back() + n * n);
    free_start_.push_back(free_start_.back() + (block ? n * (n - 1) / 2 : 0));
    for (Index r = 0; r < n; ++r) dim_pos_[static_cast<size_t>(dims[static_cast<size_t>(r)])] = r;
  }
}

template <class T>
Index GaussianPolicyT<T>::block_size(int k) const {
  return block_start_[static_cast<size_t>(k) + 1] - block_start_[static_cast<size_t>(k)];
}

template <class T>
Index GaussianPolicyT<T>::free_index(int k, Index i, Index j) const {
  const Index n = block_size(k);
  // Column j of the strict lower triangle holds n - 1 - j entries.
  return free_start_[static_cast<size_t>(k)] + j * n - j * (j + 1) / 2 + (i - j - 1);
}

template <class T>
Index GaussianPolicyT<T>::param_index(Index i, Index j) const {
  POSA_REQUIRE(i >= 0 && i < act_dim() && j >= 0 && j < act_dim(),
               "policy covariance entry (" + std::to_string(i) + ", " + std::to_string(j) +
                   ") is outside " + std::to_string(act_dim()) + "x" + std::to_string(act_dim()));
  if (i == j) return net_.num_params() + i;
  if (!is_free(i, j)) return -1;
  return free_index(partition_.block_of(static_cast<int>(i)), dim_pos_[static_cast<size_t>(i)],
                    dim_pos_[static_cast<size_t>(j)]);
}

template <class T>
template <class F>
void GaussianPolicyT<T>::for_each_cov_param(F&& f) const {
  const Index net = net_.num_params();
  for (Index i = 0; i < act_dim(); ++i) f(i, i, net + i);
  if (config_.covariance == Covariance::kDiag) return;
  for (int k = 0; k < partition_.num_blocks(); ++k) {
    const auto& dims = partition_.block(k);
    Index p = free_start_[static_cast<size_t>(k)];
    for (size_t j = 0; j < dims.size(); ++j)
      for (size_t i = j + 1; i < dims.size(); ++i) f(Index{dims[i]}, Index{dims[j]}, p++);
  }
}

template <class T>
std::vector<Index> GaussianPolicyT<T>::param_map_to(const GaussianPolicyT& other) const {
  const Index net = net_.num_params();
  POSA_REQUIRE(other.act_dim() == act_dim() && other.mean_network().num_params() == net,
               "policy parameter map: the two policies differ in their mean network or action");
  std::vector<Index> map(static_cast<size_t>(num_params()));
  for (Index p = 0; p < net; ++p) map[static_cast<size_t>(p)] = p;
  for_each_cov_param(
      [&](Index i, Index j, Index p) { map[static_cast<size_t>(p)] = other.param_index(i, j); });
  return map;
}

template <class T>
typename GaussianPolicyT<T>::Mat GaussianPolicyT<T>::cov_matrix() const {
  Mat c = Mat::Zero(act_dim(), act_dim());
  for_each_cov_param([&](Index i, Index j, Index p) { c(i, j) = params_[p]; });
  return c;
}

template <class T>
void GaussianPolicyT<T>::set_cov_matrix(const Eigen::Ref<const Mat>& c) {
  POSA_REQUIRE(c.rows() == act_dim() && c.cols() == act_dim(),
               "policy covariance matrix is " + std::to_string(c.rows()) + "x" +
                   std::to_string(c.cols()) + ", expected " + std::to_string(act_dim()) + "x" +
                   std::to_string(act_dim()));
  for_each_cov_param([&](Index i, Index j, Index p) { params_[p] = c(i, j); });
}

template <class T>
typename GaussianPolicyT<T>::Vec GaussianPolicyT<T>::full_layout(
    const Eigen::Ref<const Vec>& compact) const {
  POSA_REQUIRE(compact.size() == num_params(),
               "policy parameter vector has " + std::to_string(compact.size()) +
                   " values, expected " + std::to_string(num_params()));
  const Index net = net_.num_params(), m = act_dim();
  Vec full = Vec::Zero(net + m * m);
  full.head(net) = compact.head(net);
  for_each_cov_param([&](Index i, Index j, Index p) { full[net + j * m + i] = compact[p]; });
  return full;
}

template <class T>
typename GaussianPolicyT<T>::Vec GaussianPolicyT<T>::compact_layout(
    const Eigen::Ref<const Vec>& full) const {
  const Index net = net_.num_params(), m = act_dim();
  POSA_REQUIRE(full.size() == net + m * m, "policy vector in the m x m layout has " +
                                               std::to_string(full.size()) + " values, expected " +
                                               std::to_string(net + m * m));
  Vec compact(num_params());
  compact.head(net) = full.head(net);
  for_each_cov_param([&](Index i, Index j, Index p) { compact[p] = full[net + j * m + i]; });
  return compact;
}

template <class T>
void GaussianPolicyT<T>::pack_factor(Vec& packed) const {
  const auto log_l = log_std();
  if (config_.covariance == Covariance::kDiag) {
    packed = log_l.array().exp().matrix();
    return;
  }
  packed.resize(packed_start_.back());
  for (int k = 0; k < partition_.num_blocks(); ++k) {
    const auto& dims = partition_.block(k);
    const auto n = static_cast<Index>(dims.size());
    Eigen::Map<Mat> lk(packed.data() + packed_start_[static_cast<size_t>(k)], n, n);
    const T* free = params_.data() + free_start_[static_cast<size_t>(k)];
    for (Index j = 0; j < n; ++j) {
      for (Index i = 0; i < j; ++i) lk(i, j) = T(0);
      lk(j, j) = std::exp(log_l(dims[static_cast<size_t>(j)]));
      for (Index i = j + 1; i < n; ++i) lk(i, j) = *free++;
    }
  }
}

template <class T>
void GaussianPolicyT<T>::gather_rows(const Eigen::Ref<const Mat>& x, Mat& rows) const {
  rows.resize(x.rows(), x.cols());
  for (Index b = 0; b < x.cols(); ++b)
    for (Index r = 0; r < x.rows(); ++r) rows(r, b) = x(order_[static_cast<size_t>(r)], b);
}

template <class T>
void GaussianPolicyT<T>::scatter_rows(const Mat& rows, Eigen::Ref<Mat> x) const {
  for (Index b = 0; b < x.cols(); ++b)
    for (Index r = 0; r < x.rows(); ++r) x(order_[static_cast<size_t>(r)], b) = rows(r, b);
}

template <class T>
void GaussianPolicyT<T>::solve_rows(const Vec& packed, Mat& rows, bool transpose,
                                    Vec& inv_diag) const {
  const int num_blocks = partition_.num_blocks();
  inv_diag.resize(act_dim());
  for (int k = 0; k < num_blocks; ++k) {
    const Index n = block_size(k), start = block_start_[static_cast<size_t>(k)];
    const T* l = packed.data() + packed_start_[static_cast<size_t>(k)];
    for (Index i = 0; i < n; ++i) inv_diag[start + i] = T(1) / l[i * n + i];
  }
  for (Index b = 0; b < rows.cols(); ++b) {
    T* x = rows.col(b).data();
    for (int k = 0; k < num_blocks; ++k) {
      const Index n = block_size(k);
      if (n > kSmallBlock) continue;
      const T* l = packed.data() + packed_start_[static_cast<size_t>(k)];
      const Index start = block_start_[static_cast<size_t>(k)];
      if (transpose) {
        small_lower_transpose_solve(l, inv_diag.data() + start, n, x + start);
      } else {
        small_lower_solve(l, inv_diag.data() + start, n, x + start);
      }
    }
  }
  for (int k = 0; k < num_blocks; ++k) {
    const Index n = block_size(k);
    if (n <= kSmallBlock) continue;
    const Eigen::Map<const Mat> lk(packed.data() + packed_start_[static_cast<size_t>(k)], n, n);
    auto block = rows.middleRows(block_start_[static_cast<size_t>(k)], n);
    if (transpose) {
      lk.template triangularView<Eigen::Lower>().transpose().solveInPlace(block);
    } else {
      lk.template triangularView<Eigen::Lower>().solveInPlace(block);
    }
  }
}

template <class T>
void GaussianPolicyT<T>::add_factor_gradient(const Mat& u_rows, const Mat& v_rows, T* grad,
                                             Workspace& ws) const {
  const Index m = act_dim();
  const auto log_l = log_std();
  T* g_log_l = grad + net_.num_params();
  // The entries below come from dot products of rows of u and v over the
  // batch: of their transposes' columns, which are contiguous (a row of
  // an act_dim x batch matrix is read at a stride of act_dim).
  ws.u_t = u_rows.transpose();
  ws.v_t = v_rows.transpose();
  const Mat& u = ws.u_t;
  const Mat& v = ws.v_t;
  // d(log L_ii): dJ/dL_ii L_ii.
  if (config_.covariance == Covariance::kDiag) {
    for (Index i = 0; i < m; ++i) g_log_l[i] += u.col(i).dot(v.col(i)) * std::exp(log_l(i));
    return;
  }
  // A block this large takes its n x n products from one matrix product, a
  // smaller one from dot products of its rows.
  constexpr Index kProductFrom = 16;
  for (int k = 0; k < partition_.num_blocks(); ++k) {
    const auto& dims = partition_.block(k);
    const auto n = static_cast<Index>(dims.size());
    const Index start = block_start_[static_cast<size_t>(k)];
    T* g_free = grad + free_start_[static_cast<size_t>(k)];
    if (n >= kProductFrom) {
      ws.block_grad.resize(n, n);
      ws.block_grad.noalias() =
          u_rows.middleRows(start, n) * v_rows.middleRows(start, n).transpose();
      for (Index j = 0; j < n; ++j) {
        const int dj = dims[static_cast<size_t>(j)];
        g_log_l[dj] += ws.block_grad(j, j) * std::exp(log_l(dj));
        for (Index i = j + 1; i < n; ++i) *g_free++ += ws.block_grad(i, j);
      }
      continue;
    }
    for (Index j = 0; j < n; ++j) {
      const int dj = dims[static_cast<size_t>(j)];
      const auto vj = v.col(start + j);
      g_log_l[dj] += u.col(start + j).dot(vj) * std::exp(log_l(dj));
      for (Index i = j + 1; i < n; ++i) *g_free++ += u.col(start + i).dot(vj);
    }
  }
}

template <class T>
void GaussianPolicyT<T>::init(Rng& rng) {
  net_.init_orthogonal(params_.data(), rng, static_cast<T>(config_.hidden_gain),
                       static_cast<T>(config_.output_gain));
  if (mean_mask_.size() > 0) mask_preserving_row_norms(net_, mean_mask_, params_.data());
  params_.tail(num_params() - net_.num_params()).setZero();
  log_std().setConstant(static_cast<T>(config_.init_log_std));
}

template <class T>
void GaussianPolicyT<T>::set_partition(const Partition& partition, std::vector<Index>* moved) {
  POSA_REQUIRE(partition.num_dims() == act_dim(),
               "new partition covers " + std::to_string(partition.num_dims()) +
                   " dims but the action has " + std::to_string(act_dim()));
  const GaussianPolicyT old = *this;
  partition_ = partition;
  update_layout();
  params_.resize(free_start_.back());
  const std::vector<Index> from = param_map_to(old);
  for (Index p = 0; p < num_params(); ++p) {
    const Index q = from[static_cast<size_t>(p)];
    params_[p] = q >= 0 ? old.params_[q] : T(0);
  }
  if (moved != nullptr) *moved = from;
}

template <class T>
void GaussianPolicyT<T>::factor(Mat& out) const {
  out.setZero(act_dim(), act_dim());
  for_each_cov_param(
      [&](Index i, Index j, Index p) { out(i, j) = i == j ? std::exp(params_[p]) : params_[p]; });
}

template <class T>
typename GaussianPolicyT<T>::Mat GaussianPolicyT<T>::factor() const {
  Mat l;
  factor(l);
  return l;
}

template <class T>
const typename GaussianPolicyT<T>::Mat& GaussianPolicyT<T>::mean(const Eigen::Ref<const Mat>& obs,
                                                                 Workspace& ws) const {
  POSA_REQUIRE(obs.rows() == obs_dim(), "policy observation has " + std::to_string(obs.rows()) +
                                            " rows, expected " + std::to_string(obs_dim()));
  ws.mean = net_.forward(params_.data(), obs, ws.net);
  return ws.mean;
}

template <class T>
void GaussianPolicyT<T>::sample(const Eigen::Ref<const Mat>& obs, Rng& rng, Mat& action, Mat& xi,
                                Workspace& ws) const {
  mean(obs, ws);
  xi.resize(act_dim(), obs.cols());
  for (Index b = 0; b < xi.cols(); ++b)
    for (Index i = 0; i < xi.rows(); ++i) xi(i, b) = static_cast<T>(rng.normal());
  action = ws.mean;
  add_factor_times(xi, action, ws);
}

template <class T>
void GaussianPolicyT<T>::sample(const Eigen::Ref<const Mat>& obs, Rng& rng, Mat& action, Mat& xi,
                                Mat& log_probs, Workspace& ws) const {
  sample(obs, rng, action, xi, ws);
  block_log_densities(xi, log_probs, ws.block_constant);
}

template <class T>
void GaussianPolicyT<T>::add_factor_times(const Eigen::Ref<const Mat>& xi, Mat& out,
                                          Workspace& ws) const {
  POSA_REQUIRE(xi.rows() == act_dim() && out.rows() == act_dim() && out.cols() == xi.cols(),
               "policy factor product: xi and the output must both be act_dim x batch");
  pack_factor(ws.packed);
  if (config_.covariance == Covariance::kDiag) {
    out.array() += xi.array().colwise() * ws.packed.array();
    return;
  }
  gather_rows(xi, ws.rows);
  ws.rows_out.resize(ws.rows.rows(), ws.rows.cols());
  const int num_blocks = partition_.num_blocks();
  for (Index b = 0; b < ws.rows.cols(); ++b)
    for (int k = 0; k < num_blocks; ++k) {
      const Index n = block_size(k), start = block_start_[static_cast<size_t>(k)];
      if (n > kSmallBlock) continue;
      small_lower_times(ws.packed.data() + packed_start_[static_cast<size_t>(k)], n,
                        &ws.rows(start, b), &ws.rows_out(start, b));
    }
  for (int k = 0; k < num_blocks; ++k) {
    const Index n = block_size(k), start = block_start_[static_cast<size_t>(k)];
    if (n <= kSmallBlock) continue;
    const Eigen::Map<const Mat> lk(ws.packed.data() + packed_start_[static_cast<size_t>(k)], n, n);
    ws.rows_out.middleRows(start, n).noalias() =
        lk.template triangularView<Eigen::Lower>() * ws.rows.middleRows(start, n);
  }
  for (Index b = 0; b < out.cols(); ++b)
    for (Index r = 0; r < out.rows(); ++r)
      out(order_[static_cast<size_t>(r)], b) += ws.rows_out(r, b);
}

template <class T>
void GaussianPolicyT<T>::log_prob_blocks(const Eigen::Ref<const Mat>& obs,
                                         const Eigen::Ref<const Mat>& action, Mat& out,
                                         Workspace& ws) const {
  POSA_REQUIRE(action.rows() == act_dim() && action.cols() == obs.cols(),
               "policy action batch has shape " + std::to_string(action.rows()) + "x" +
                   std::to_string(action.cols()) + ", expected " + std::to_string(act_dim()) + "x" +
                   std::to_string(obs.cols()));
  mean(obs, ws);
  pack_factor(ws.packed);
  ws.z = action - ws.mean;
  if (config_.covariance == Covariance::kDiag) {
    ws.z.array().colwise() /= ws.packed.array();
  } else {
    // L is block-diagonal up to a permutation: each block's whitened
    // residual is one small triangular solve on its rows.
    gather_rows(ws.z, ws.z_rows);
    solve_rows(ws.packed, ws.z_rows, false, ws.inv_diag);
    scatter_rows(ws.z_rows, ws.z);
  }
  block_log_densities(ws.z, out, ws.block_constant);
}

template <class T>
void GaussianPolicyT<T>::block_log_densities(const Mat& z, Mat& out, Vec& constants) const {
  const auto log_l = log_std();
  const int num_blocks = partition_.num_blocks();
  out.resize(num_blocks, z.cols());
  constants.resize(num_blocks);
  for (int k = 0; k < num_blocks; ++k) {
    const auto& dims = partition_.block(k);
    T log_det = T(0);
    for (int d : dims) log_det += log_l(d);
    constants[k] = -log_det - T(0.5) * static_cast<T>(dims.size() * kLog2Pi);
  }
  // Column by column: z's columns are contiguous.
  for (Index b = 0; b < z.cols(); ++b)
    for (int k = 0; k < num_blocks; ++k) {
      T sq = T(0);
      for (int d : partition_.block(k)) sq += z(d, b) * z(d, b);
      out(k, b) = constants[k] - T(0.5) * sq;
    }
}

template <class T>
void GaussianPolicyT<T>::log_prob(const Eigen::Ref<const Mat>& obs,
                                  const Eigen::Ref<const Mat>& action, RowVec& out,
                                  Workspace& ws) const {
  Mat blocks;
  log_prob_blocks(obs, action, blocks, ws);
  out = blocks.colwise().sum();
}

template <class T>
T GaussianPolicyT<T>::entropy() const {
  return log_std().sum() + T(0.5) * static_cast<T>(act_dim()) * static_cast<T>(1.0 + kLog2Pi);
}

template <class T>
void GaussianPolicyT<T>::backward(const Eigen::Ref<const Mat>& obs, Workspace& ws,
                                  const Upstream& up, T* grad) const {
  const Index m = act_dim();
  const Index batch = obs.cols();
  POSA_REQUIRE(ws.mean.cols() == batch, "policy backward called without a matching forward pass");
  ws.grad_mean.setZero(m, batch);
  T* grad_log_l = grad + net_.num_params();
  const bool diag = config_.covariance == Covariance::kDiag;
  if (up.log_prob != nullptr) {
    POSA_REQUIRE(up.log_prob->rows() == partition_.num_blocks() && up.log_prob->cols() == batch,
                 "log-probability gradient must be K x batch");
    POSA_REQUIRE(ws.z.cols() == batch, "policy backward needs the preceding log_prob_blocks()");
    // With g_ib = upstream of dim i's block: dJ/dz = -g o z, so
    // dJ/dmu = u := L^{-T} (g o z) and dJ/dL = u z^T; the log-determinant
    // adds -sum_b g_ib to dJ/d(log L_ii).
    const Mat& g = *up.log_prob;
    ws.weighted.resize(m, batch);
    for (Index b = 0; b < batch; ++b)
      for (Index i = 0; i < m; ++i)
        ws.weighted(i, b) = g(partition_.block_of(static_cast<int>(i)), b) * ws.z(i, b);
    ws.block_upstream = g.rowwise().sum();
    for (Index i = 0; i < m; ++i)
      grad_log_l[i] -= ws.block_upstream[partition_.block_of(static_cast<int>(i))];
    if (diag) {
      ws.weighted.array().colwise() /= ws.packed.array();
      ws.grad_mean += ws.weighted;
      add_factor_gradient(ws.weighted, ws.z, grad, ws);
    } else {
      POSA_REQUIRE(ws.z_rows.cols() == batch,
                   "policy backward needs the preceding log_prob_blocks()");
      gather_rows(ws.weighted, ws.rows);
      solve_rows(ws.packed, ws.rows, true, ws.inv_diag);
      scatter_rows(ws.rows, ws.weighted);
      ws.grad_mean += ws.weighted;
      add_factor_gradient(ws.rows, ws.z_rows, grad, ws);
    }
  }
  if (up.reparam != nullptr) {
    POSA_REQUIRE(up.xi != nullptr, "policy backward: a reparameterised gradient needs xi");
    POSA_REQUIRE(up.reparam->rows() == m && up.reparam->cols() == batch && up.xi->rows() == m &&
                     up.xi->cols() == batch,
                 "reparameterised gradient and xi must be act_dim x batch");
    ws.grad_mean += *up.reparam;
    if (diag) {
      add_factor_gradient(*up.reparam, *up.xi, grad, ws);
    } else {
      gather_rows(*up.reparam, ws.rows);
      gather_rows(*up.xi, ws.rows_out);
      add_factor_gradient(ws.rows, ws.rows_out, grad, ws);
    }
  }
  // The entropy's gradient: dH/d(log L_ii) = 1.
  for (Index i = 0; i < m; ++i) grad_log_l[i] += up.entropy;
  net_.backward(params_.data(), obs, ws.net, ws.grad_mean, grad);
  // A dense layer's product gives the cut weights gradients too; a sparse
  // layer adds none, so only the dense layers' weights are masked.
  if (mean_mask_.size() > 0)
    for (Index l = 0; l < net_.num_layers(); ++l)
      if (!net_.sparse(l))
        net_.weight(grad, l).array() *= net_.weight(mean_mask_.data(), l).array();
}

template <class T>
nn::ParamSpans GaussianPolicyT<T>::live_spans() const {
  nn::ParamSpans live;
  net_.add_live_spans(0, live);
  live.add(net_.num_params(), num_params() - net_.num_params());
  return live;
}

template <class T>
void GaussianPolicyT<T>::kl(const Eigen::Ref<const Mat>& mean_old,
                            const Eigen::Ref<const Mat>& factor_old,
                            const Eigen::Ref<const Mat>& mean_new,
                            const Eigen::Ref<const Mat>& factor_new, RowVec& out) {
  const Index m = mean_old.rows();
  const auto ln = factor_new.template triangularView<Eigen::Lower>();
  // tr(Sigma_new^{-1} Sigma_old) = ||L_new^{-1} L_old||_F^2
  Mat whitened_old = factor_old.template triangularView<Eigen::Lower>();
  ln.solveInPlace(whitened_old);
  const T trace = whitened_old.squaredNorm();
  T log_det_ratio = T(0);
  for (Index i = 0; i < m; ++i) log_det_ratio += std::log(factor_new(i, i) / factor_old(i, i));
  Mat diff = mean_new - mean_old;
  ln.solveInPlace(diff);
  out =
      (T(0.5) * (diff.colwise().squaredNorm().array() + trace - static_cast<T>(m)) + log_det_ratio)
          .matrix();
}

template <class T>
void GaussianPolicyT<T>::save(io::ByteWriter& out) const {
  out.put<std::int64_t>(obs_dim());
  out.put<std::int64_t>(act_dim());
  out.put_string(covariance_name(config_.covariance));
  out.put_string(partition_.to_string());
  net_.save(out, params_.data());
  out.put_matrix(cov_matrix());
}

template <class T>
void GaussianPolicyT<T>::load(io::ByteReader& in) {
  const auto obs = in.get<std::int64_t>();
  const auto act = in.get<std::int64_t>();
  POSA_REQUIRE(obs == obs_dim() && act == act_dim(),
               in.what() + ": policy sizes " + std::to_string(obs) + "/" + std::to_string(act) +
                   " differ from " + std::to_string(obs_dim()) + "/" + std::to_string(act_dim()));
  const std::string cov = in.get_string();
  POSA_REQUIRE(cov == covariance_name(config_.covariance),
               in.what() + ": policy covariance '" + cov + "' differs from '" +
                   covariance_name(config_.covariance) + "'");
  GaussianPolicyT loaded(config_, Partition::parse(static_cast<int>(act), in.get_string()));
  loaded.params_.head(net_.num_params()) = params_.head(net_.num_params());
  net_.load(in, loaded.params_.data());
  // The m x m C of every checkpoint; entries that are not free are not read.
  loaded.set_cov_matrix(in.get_matrix<T>(act_dim(), act_dim(), "policy covariance"));
  *this = std::move(loaded);
}

template class GaussianPolicyT<float>;
template class GaussianPolicyT<double>;

}  // namespace posa::policy
