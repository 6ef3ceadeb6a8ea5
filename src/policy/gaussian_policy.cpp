#include "posa/policy/gaussian_policy.hpp"

#include <cmath>
#include <numbers>

#include "posa/core/error.hpp"
#include "posa/io/bytes.hpp"

namespace posa::policy {
namespace {

constexpr double kLog2Pi = 1.8378770664093453;  // log(2 pi)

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
  params_ = Vec::Zero(net_.num_params() + config.act_dim * config.act_dim);
  update_free_mask();
  if (!config.mean_factors.empty())
    mean_mask_ = factored_mask<T>(net_, config.mean_factors, config.obs_dim, config.act_dim);
}

template <class T>
Eigen::Map<typename GaussianPolicyT<T>::Mat> GaussianPolicyT<T>::cov_params() {
  return {params_.data() + net_.num_params(), act_dim(), act_dim()};
}

template <class T>
Eigen::Map<const typename GaussianPolicyT<T>::Mat> GaussianPolicyT<T>::cov_params() const {
  return {params_.data() + net_.num_params(), act_dim(), act_dim()};
}

template <class T>
void GaussianPolicyT<T>::update_free_mask() {
  const Index m = act_dim();
  free_ = Mat::Zero(m, m);
  if (config_.covariance == Covariance::kDiag) return;
  for (Index j = 0; j < m; ++j)
    for (Index i = j + 1; i < m; ++i)
      if (partition_.same_block(static_cast<int>(i), static_cast<int>(j))) free_(i, j) = T(1);
}

template <class T>
void GaussianPolicyT<T>::init(Rng& rng) {
  net_.init_orthogonal(params_.data(), rng, static_cast<T>(config_.hidden_gain),
                       static_cast<T>(config_.output_gain));
  if (mean_mask_.size() > 0) mask_preserving_row_norms(net_, mean_mask_, params_.data());
  auto c = cov_params();
  c.setZero();
  c.diagonal().setConstant(static_cast<T>(config_.init_log_std));
}

template <class T>
void GaussianPolicyT<T>::set_partition(const Partition& partition) {
  POSA_REQUIRE(partition.num_dims() == act_dim(),
               "new partition covers " + std::to_string(partition.num_dims()) +
                   " dims but the action has " + std::to_string(act_dim()));
  // Remap L, not C: an off-diagonal C entry that was not free under the old
  // partition is not part of L (L_ij = 0 there) even if it holds a stale
  // value (e.g. left by optimiser momentum after an earlier split), so it
  // must come back as zero when the new partition frees it.
  const Mat old_free = free_;
  partition_ = partition;
  update_free_mask();
  auto c = cov_params();
  const Index m = act_dim();
  for (Index j = 0; j < m; ++j)
    for (Index i = 0; i < m; ++i)
      if (i != j && (free_(i, j) == T(0) || old_free(i, j) == T(0))) c(i, j) = T(0);
}

template <class T>
void GaussianPolicyT<T>::factor(Mat& out) const {
  const auto c = cov_params();
  out.resize(act_dim(), act_dim());
  out = c.cwiseProduct(free_);
  out.diagonal() = c.diagonal().array().exp().matrix();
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
  factor(ws.factor);
  xi.resize(act_dim(), obs.cols());
  for (Index b = 0; b < xi.cols(); ++b)
    for (Index i = 0; i < xi.rows(); ++i) xi(i, b) = static_cast<T>(rng.normal());
  action.resize(act_dim(), obs.cols());
  action.noalias() = ws.factor.template triangularView<Eigen::Lower>() * xi;
  action += ws.mean;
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
  factor(ws.factor);
  ws.z = action - ws.mean;
  // L is block-diagonal up to a permutation, so one triangular solve with the
  // whole factor gives every block's whitened residual at once.
  ws.factor.template triangularView<Eigen::Lower>().solveInPlace(ws.z);
  const auto c = cov_params();
  const int num_blocks = partition_.num_blocks();
  out.resize(num_blocks, obs.cols());
  for (int k = 0; k < num_blocks; ++k) {
    const auto& dims = partition_.block(k);
    T log_det = T(0);
    for (int d : dims) log_det += c(d, d);
    const T constant = -log_det - T(0.5) * static_cast<T>(dims.size() * kLog2Pi);
    for (Index b = 0; b < obs.cols(); ++b) {
      T sq = T(0);
      for (int d : dims) sq += ws.z(d, b) * ws.z(d, b);
      out(k, b) = constant - T(0.5) * sq;
    }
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
  const auto c = cov_params();
  return c.diagonal().sum() + T(0.5) * static_cast<T>(act_dim()) * static_cast<T>(1.0 + kLog2Pi);
}

template <class T>
void GaussianPolicyT<T>::backward(const Eigen::Ref<const Mat>& obs, Workspace& ws,
                                  const Upstream& up, T* grad) const {
  const Index m = act_dim();
  const Index batch = obs.cols();
  POSA_REQUIRE(ws.mean.cols() == batch, "policy backward called without a matching forward pass");
  ws.grad_mean.setZero(m, batch);
  ws.grad_l.setZero(m, m);
  Eigen::Map<Mat> grad_c(grad + net_.num_params(), m, m);
  if (up.log_prob != nullptr) {
    POSA_REQUIRE(up.log_prob->rows() == partition_.num_blocks() && up.log_prob->cols() == batch,
                 "log-probability gradient must be K x batch");
    POSA_REQUIRE(ws.z.cols() == batch, "policy backward needs the preceding log_prob_blocks()");
    // With g_ib = upstream of dim i's block: dJ/dz = -g o z, so
    // dJ/dmu = u := L^{-T} (g o z) and dJ/dL = u z^T; the log-determinant
    // adds -sum_b g_ib to dJ/d(log L_ii).
    ws.weighted.resize(m, batch);
    for (Index i = 0; i < m; ++i) {
      const int k = partition_.block_of(static_cast<int>(i));
      ws.weighted.row(i) = up.log_prob->row(k).cwiseProduct(ws.z.row(i));
      grad_c(i, i) -= up.log_prob->row(k).sum();
    }
    ws.factor.template triangularView<Eigen::Lower>().transpose().solveInPlace(ws.weighted);
    ws.grad_mean += ws.weighted;
    ws.grad_l.noalias() += ws.weighted * ws.z.transpose();
  }
  if (up.reparam != nullptr) {
    POSA_REQUIRE(up.xi != nullptr, "policy backward: a reparameterised gradient needs xi");
    POSA_REQUIRE(up.reparam->rows() == m && up.reparam->cols() == batch && up.xi->rows() == m &&
                     up.xi->cols() == batch,
                 "reparameterised gradient and xi must be act_dim x batch");
    ws.grad_mean += *up.reparam;
    ws.grad_l.noalias() += *up.reparam * up.xi->transpose();
  }
  // Chain rule into C: free off-diagonal entries are L itself, the diagonal
  // is log L_ii; everything else is not a parameter.
  grad_c += ws.grad_l.cwiseProduct(free_);
  const auto c = cov_params();
  for (Index i = 0; i < m; ++i) grad_c(i, i) += ws.grad_l(i, i) * std::exp(c(i, i)) + up.entropy;
  net_.backward(params_.data(), obs, ws.net, ws.grad_mean, grad);
  if (mean_mask_.size() > 0) {
    Eigen::Map<Vec> g(grad, mean_mask_.size());
    g.array() *= mean_mask_.array();
  }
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
  out.put_matrix(cov_params());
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
  Partition partition = Partition::parse(static_cast<int>(act), in.get_string());
  Vec params = params_;
  net_.load(in, params.data());
  Eigen::Map<Mat>(params.data() + net_.num_params(), act_dim(), act_dim()) =
      in.get_matrix<T>(act_dim(), act_dim(), "policy covariance");
  partition_ = std::move(partition);
  params_ = std::move(params);
  update_free_mask();
}

template class GaussianPolicyT<float>;
template class GaussianPolicyT<double>;

}  // namespace posa::policy
