#include "posa/critic/wide_deep.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <numeric>
#include <string>
#include <utility>

#include "posa/core/error.hpp"
#include "posa/io/bytes.hpp"

namespace posa::critic {

namespace {

// Runs before the networks are built, so that a bad size is reported in the
// critic's terms rather than as a network-shape error.
const WideDeepConfig& validated(const WideDeepConfig& c) {
  POSA_REQUIRE(c.obs_dim > 0,
               "critic observation size must be positive, got " + std::to_string(c.obs_dim));
  POSA_REQUIRE(c.act_dim > 0,
               "critic action size must be positive, got " + std::to_string(c.act_dim));
  POSA_REQUIRE(c.n_fm > 0,
               "critic factorization size (n_fm) must be positive, got " + std::to_string(c.n_fm));
  return c;
}

// Rows of the state network's output: w0, w1, d, then V column by column.
Index num_heads(const WideDeepConfig& c) {
  return 1 + 2 * c.act_dim + c.act_dim * c.n_fm;
}

std::string sizes_text(const std::vector<std::int64_t>& sizes) {
  if (sizes.empty()) return "none";
  std::string s;
  for (size_t i = 0; i < sizes.size(); ++i) {
    if (i > 0) s += 'x';
    s += std::to_string(sizes[i]);
  }
  return s;
}

std::string activation_text(std::int32_t a) {
  if (a == static_cast<std::int32_t>(nn::Activation::kTanh) ||
      a == static_cast<std::int32_t>(nn::Activation::kRelu))
    return nn::activation_name(static_cast<nn::Activation>(a));
  return "unknown (" + std::to_string(a) + ")";
}

void put_sizes(io::ByteWriter& out, const std::vector<Index>& sizes) {
  out.put<std::uint64_t>(sizes.size());
  for (Index s : sizes) out.put<std::int64_t>(s);
}

void check_sizes(io::ByteReader& in, const std::vector<Index>& expected, const char* what) {
  const auto n = in.get<std::uint64_t>();
  // A corrupted count must not make us reserve an absurd vector.
  POSA_REQUIRE(n <= in.remaining() / sizeof(std::int64_t),
               in.what() + " is truncated or corrupted (a length exceeds the data)");
  std::vector<std::int64_t> got(static_cast<size_t>(n));
  for (auto& g : got) g = in.get<std::int64_t>();
  const std::vector<std::int64_t> want(expected.begin(), expected.end());
  POSA_REQUIRE(got == want, in.what() + ": critic " + what + " hidden sizes " + sizes_text(got) +
                                ", expected " + sizes_text(want));
}

void check_size(io::ByteReader& in, Index expected, const char* what) {
  const auto got = in.get<std::int64_t>();
  POSA_REQUIRE(got == expected, in.what() + ": critic " + what + " " + std::to_string(got) +
                                    ", expected " + std::to_string(expected));
}

}  // namespace

template <class T>
WideDeepCriticT<T>::WideDeepCriticT(const WideDeepConfig& config)
    : config_(validated(config)),
      state_net_(config_.obs_dim, config_.state_hidden, num_heads(config_), config_.activation),
      deep_net_(config_.obs_dim + config_.act_dim, config_.deep_hidden, 1, config_.activation) {}

template <class T>
Index WideDeepCriticT<T>::num_params() const {
  return state_net_.num_params() + deep_net_.num_params() + 2;
}

template <class T>
void WideDeepCriticT<T>::init(T* params, Rng& rng) const {
  // Small output layers start the critic near Q = 0, so the first fit is not
  // fighting a large random quadratic in the action.
  const T hidden_gain = static_cast<T>(std::numbers::sqrt2);
  const T output_gain = T(0.01);
  state_net_.init_orthogonal(params, rng, hidden_gain, output_gain);
  deep_net_.init_orthogonal(params + state_net_.num_params(), rng, hidden_gain, output_gain);
  // beta_1 = -1: V V^T is positive semidefinite, while the advantage of a
  // policy is concave in the action near its optimum. With beta_1 > 0 the
  // factorization machine could only express negative interactions by a
  // long detour through beta_1's sign; measured on Quadratic-m40-k8, the
  // in-block / cross-block ratio of the fitted interactions is 2.3 with
  // beta_1 = 1 at the start and 5.7 with beta_1 = -1.
  params[num_params() - 2] = T(-1);
  params[num_params() - 1] = T(1);
}

template <class T>
const typename WideDeepCriticT<T>::RowVec& WideDeepCriticT<T>::forward(
    const T* params, const Eigen::Ref<const Mat>& obs, const Eigen::Ref<const Mat>& act,
    Cache& cache) const {
  const Index n = obs_dim(), m = act_dim(), k = n_fm();
  POSA_REQUIRE(obs.rows() == n, "critic observation has " + std::to_string(obs.rows()) +
                                    " rows, expected " + std::to_string(n));
  POSA_REQUIRE(act.rows() == m, "critic action has " + std::to_string(act.rows()) +
                                    " rows, expected " + std::to_string(m));
  POSA_REQUIRE(act.cols() == obs.cols(), "critic got " + std::to_string(obs.cols()) +
                                             " observations but " + std::to_string(act.cols()) +
                                             " actions");
  const Index batch = obs.cols();
  const T beta1 = params[num_params() - 2];
  const T beta2 = params[num_params() - 1];

  const Mat& heads = state_net_.forward(params, obs, cache.state_net);
  cache.deep_input.resize(n + m, batch);
  cache.deep_input.topRows(n) = obs;
  cache.deep_input.bottomRows(m) = act;
  const Mat& deep =
      deep_net_.forward(params + state_net_.num_params(), cache.deep_input, cache.deep_net);

  const auto a = act.array();
  const auto w1 = heads.middleRows(1, m).array();
  const auto d = heads.middleRows(1 + m, m).array();
  cache.wide.resize(batch);
  cache.wide = heads.row(0);
  cache.wide.array() += (w1 * a).colwise().sum() + T(0.5) * (d * a.square()).colwise().sum();
  // Factorization machine: sum_{i<j} (V V^T)_ij a_i a_j
  //   = 1/2 sum_f [ (sum_i V_if a_i)^2 - sum_i (V_if a_i)^2 ],
  // O(m n_fm) per sample instead of O(m^2).
  cache.vta.resize(k, batch);
  for (Index f = 0; f < k; ++f) {
    const auto va = heads.middleRows(1 + 2 * m + f * m, m).array() * a;
    cache.vta.row(f) = va.colwise().sum();
    cache.wide.array() +=
        T(0.5) * (cache.vta.row(f).array().square() - va.square().colwise().sum());
  }
  cache.deep = deep.row(0);
  cache.q.resize(batch);
  cache.q = beta1 * cache.wide + beta2 * cache.deep;
  return cache.q;
}

template <class T>
void WideDeepCriticT<T>::block_mean_values(const T* params, const Eigen::Ref<const Mat>& obs,
                                           const Eigen::Ref<const Mat>& act,
                                           const Eigen::Ref<const Mat>& mean,
                                           const std::vector<std::vector<int>>& blocks, Cache& c,
                                           Mat& out, ThreadPool* pool) const {
  const Index n = obs_dim(), m = act_dim(), batch = obs.cols();
  POSA_REQUIRE(obs.rows() == n && act.rows() == m && mean.rows() == m && act.cols() == batch &&
                   mean.cols() == batch,
               "critic block values: observations, actions and means disagree in size");
  const T* deep_params = params + state_net_.num_params();
  const Mat& heads = state_net_.forward(params, obs, c.state_net);
  out.resize(static_cast<Index>(blocks.size()), batch);
  batch_wide_terms(heads, act, c);
  // The deep net's first pre-activation on [s; a]; a block's moves it by
  // W_0's columns of its dims times their change. Then a chunk of columns
  // is a task: its wide values, and the deep net's upper layers for each
  // block. Each task writes its own columns of out, so the result does not
  // depend on the threads.
  const auto w_first = deep_net_.weight(deep_params, 0);
  c.deep_pre.noalias() = w_first.leftCols(n) * obs;
  c.deep_pre.noalias() += w_first.rightCols(m) * act;
  c.deep_pre.colwise() += deep_net_.bias(deep_params, 0);
  c.block_change = mean - act;
  const auto chunks = static_cast<int>((batch + kBlockValueChunk - 1) / kBlockValueChunk);
  if (c.chunk_scratch.size() < static_cast<size_t>(chunks))
    c.chunk_scratch.resize(static_cast<size_t>(chunks));
  // The task captures `this` and one pointer, which std::function holds
  // without allocating.
  struct Inputs {
    const T* params;
    const Mat& heads;
    const Eigen::Ref<const Mat>& act;
    const Eigen::Ref<const Mat>& mean;
    const std::vector<std::vector<int>>& blocks;
    Cache& cache;
    Mat& out;
  } in{params, heads, act, mean, blocks, c, out};
  const std::function<void(int)> chunk_values = [this, &in](int task) {
    const Index batch = in.act.cols();
    const Index c0 = task * kBlockValueChunk, w = std::min(kBlockValueChunk, batch - c0);
    ChunkScratch& scratch = in.cache.chunk_scratch[static_cast<size_t>(task)];
    block_wide_values(in.params, in.heads, in.act, in.mean, in.blocks, in.cache, scratch, c0, w,
                      in.out);
    block_deep_values(in.params, in.blocks, in.cache, scratch, c0, w, in.out);
  };
  if (pool != nullptr) {
    pool->run(chunks, chunk_values);
  } else {
    for (int task = 0; task < chunks; ++task) chunk_values(task);
  }
}

template <class T>
void WideDeepCriticT<T>::block_deep_values(const T* params,
                                           const std::vector<std::vector<int>>& blocks,
                                           const Cache& c, ChunkScratch& scratch, Index c0, Index w,
                                           Mat& out) const {
  const T beta2 = params[num_params() - 1];
  const T* deep_params = params + state_net_.num_params();
  const auto w_first = deep_net_.weight(deep_params, 0);
  const Index n = obs_dim();
  for (size_t j = 0; j < blocks.size(); ++j) {
    scratch.block_pre = c.deep_pre.middleCols(c0, w);
    for (int i : blocks[j])
      scratch.block_pre.noalias() += w_first.col(n + i) * c.block_change.row(i).segment(c0, w);
    const Mat& deep =
        deep_net_.forward_from_pre_activation(deep_params, scratch.block_pre, scratch.net);
    out.row(static_cast<Index>(j)).segment(c0, w) += beta2 * deep.row(0);
  }
}

template <class T>
void WideDeepCriticT<T>::batch_wide_terms(const Mat& heads, const Eigen::Ref<const Mat>& act,
                                          Cache& c) const {
  const Index m = act_dim(), k = n_fm(), batch = act.cols();
  const auto a = act.array();
  // The batch's own terms of the wide part.
  c.linear = (heads.middleRows(1, m).array() * a).colwise().sum();
  c.diagonal = T(0.5) * (heads.middleRows(1 + m, m).array() * a.square()).colwise().sum();
  c.vta.resize(k, batch);
  c.vta_sq.resize(k, batch);
  for (Index f = 0; f < k; ++f) {
    const auto va = heads.middleRows(1 + 2 * m + f * m, m).array() * a;
    c.vta.row(f) = va.colwise().sum();
    c.vta_sq.row(f) = va.square().colwise().sum();
  }
}

template <class T>
void WideDeepCriticT<T>::block_wide_values(const T* params, const Mat& heads,
                                           const Eigen::Ref<const Mat>& act,
                                           const Eigen::Ref<const Mat>& mean,
                                           const std::vector<std::vector<int>>& blocks,
                                           const Cache& c, ChunkScratch& scratch, Index c0, Index w,
                                           Mat& out) const {
  const Index m = act_dim(), k = n_fm();
  const T beta1 = params[num_params() - 2];
  // Column by column: a sample's heads (1 + (2 + n_fm) m values) stay in
  // the cache while all its blocks read them. Row by row over the batch,
  // every read of a head was a cache miss: 365 ms for the 2048 samples of
  // one block at m = 400, n_fm = 8.
  scratch.vta.resize(k);
  scratch.sq.resize(k);
  T* vta = scratch.vta.data();
  T* sq = scratch.sq.data();
  for (Index b = c0; b < c0 + w; ++b) {
    const T* h = heads.col(b).data();
    const T* v = h + 1 + 2 * m;
    for (size_t j = 0; j < blocks.size(); ++j) {
      T linear = c.linear[b], diagonal = c.diagonal[b];
      for (Index f = 0; f < k; ++f) {
        vta[f] = c.vta(f, b);
        sq[f] = c.vta_sq(f, b);
      }
      for (int i : blocks[j]) {
        // Dim i moves from a_i to mean_i: delta and the change of its square.
        const T delta = mean(i, b) - act(i, b);
        const T squares = mean(i, b) * mean(i, b) - act(i, b) * act(i, b);
        linear += h[1 + i] * delta;
        diagonal += T(0.5) * h[1 + m + i] * squares;
        for (Index f = 0; f < k; ++f) {
          const T vi = v[f * m + i];
          vta[f] += vi * delta;
          sq[f] += vi * vi * squares;
        }
      }
      T fm = 0;
      for (Index f = 0; f < k; ++f) fm += vta[f] * vta[f] - sq[f];
      out(static_cast<Index>(j), b) = beta1 * (h[0] + linear + diagonal + T(0.5) * fm);
    }
  }
}

template <class T>
void WideDeepCriticT<T>::backward(const T* params, const Eigen::Ref<const Mat>& obs,
                                  const Eigen::Ref<const Mat>& act, Cache& cache,
                                  const Eigen::Ref<const RowVec>& grad_q, T* grad_params,
                                  Mat* grad_action) const {
  const Index m = act_dim(), k = n_fm();
  const Index batch = obs.cols();
  POSA_REQUIRE(!cache.state_net.out.empty() && cache.q.cols() == batch && act.cols() == batch &&
                   act.rows() == m && obs.rows() == obs_dim() && cache.deep_input.cols() == batch,
               "critic backward called without a matching forward pass");
  POSA_REQUIRE(grad_q.cols() == batch, "critic output gradient has " +
                                           std::to_string(grad_q.cols()) + " columns, expected " +
                                           std::to_string(batch));
  if (grad_params == nullptr && grad_action == nullptr) return;
  const Index state_params = state_net_.num_params();
  const T beta1 = params[num_params() - 2];
  const T beta2 = params[num_params() - 1];
  const Mat& heads = cache.state_net.out.back();
  const auto a = act.array();

  cache.wide_scale.resize(batch);
  cache.wide_scale = beta1 * grad_q;
  const auto c = cache.wide_scale.array();

  if (grad_params != nullptr) {
    // dQ/dw0 = beta_1, dQ/dw1_i = beta_1 a_i, dQ/dd_i = beta_1 a_i^2 / 2 and
    // dQ/dV_if = beta_1 a_i ((V^T a)_f - V_if a_i), the last because the
    // diagonal i = j is excluded from the pairwise sum.
    Mat& hg = cache.heads_grad;
    hg.resize(heads.rows(), batch);
    hg.row(0) = cache.wide_scale;
    hg.middleRows(1, m).array() = a.rowwise() * c;
    hg.middleRows(1 + m, m).array() = T(0.5) * (a.square().rowwise() * c);
    for (Index f = 0; f < k; ++f) {
      const auto v = heads.middleRows(1 + 2 * m + f * m, m).array();
      hg.middleRows(1 + 2 * m + f * m, m).array() =
          (((-(v * a)).rowwise() + cache.vta.row(f).array()) * a).rowwise() * c;
    }
    state_net_.backward(params, obs, cache.state_net, hg, grad_params, nullptr);
    grad_params[num_params() - 2] += (grad_q.array() * cache.wide.array()).sum();
    grad_params[num_params() - 1] += (grad_q.array() * cache.deep.array()).sum();
  }

  T* deep_grad_params = nullptr;
  if (grad_params != nullptr) {
    deep_grad_params = grad_params + state_params;
  } else {
    // Mlp::backward always produces parameter gradients; give it somewhere
    // to put them.
    cache.deep_param_scratch.resize(deep_net_.num_params());
    cache.deep_param_scratch.setZero();
    deep_grad_params = cache.deep_param_scratch.data();
  }
  cache.deep_grad.resize(1, batch);
  cache.deep_grad = beta2 * grad_q;
  deep_net_.backward(params + state_params, cache.deep_input, cache.deep_net, cache.deep_grad,
                     deep_grad_params, grad_action != nullptr ? &cache.deep_input_grad : nullptr);

  if (grad_action != nullptr) {
    // dA_wide/da_i = w1_i + d_i a_i + (V V^T a)_i - ||V_i||^2 a_i.
    Mat& ga = *grad_action;
    ga.resize(m, batch);
    ga.array() = heads.middleRows(1, m).array() + heads.middleRows(1 + m, m).array() * a;
    for (Index f = 0; f < k; ++f) {
      const auto v = heads.middleRows(1 + 2 * m + f * m, m).array();
      ga.array() += (v.rowwise() * cache.vta.row(f).array()) - v.square() * a;
    }
    ga.array() = ga.array().rowwise() * c;
    ga += cache.deep_input_grad.bottomRows(m);
  }
}

template <class T>
void WideDeepCriticT<T>::action_gradient(const T* params, const Eigen::Ref<const Mat>& obs,
                                         const Eigen::Ref<const Mat>& act, Cache& cache,
                                         Mat& grad_action) const {
  forward(params, obs, act, cache);
  cache.ones.resize(obs.cols());
  cache.ones.setOnes();
  backward(params, obs, act, cache, cache.ones, nullptr, &grad_action);
}

template <class T>
void WideDeepCriticT<T>::interaction(const T* params, const Cache& cache, Index b, Mat& out) const {
  POSA_REQUIRE(!cache.state_net.out.empty(), "critic interaction needs a forward pass first");
  const Mat& heads = cache.state_net.out.back();
  POSA_REQUIRE(b >= 0 && b < heads.cols(), "critic interaction: column " + std::to_string(b) +
                                               " outside the batch of " +
                                               std::to_string(heads.cols()));
  const Index m = act_dim();
  const Eigen::Map<const Mat> v(heads.col(b).data() + 1 + 2 * m, m, n_fm());
  out.resize(m, m);
  out.noalias() = v * v.transpose();
  out *= params[num_params() - 2];
}

namespace {

// The checks of the interaction statistics: a forward pass in cache, and
// an act_dim x act_dim sum.
template <class Cache>
void check_interaction_sum(const Cache& cache, const MatrixD& sum, Index m) {
  POSA_REQUIRE(!cache.state_net.out.empty(),
               "critic interaction statistic needs a forward pass first");
  POSA_REQUIRE(sum.rows() == m && sum.cols() == m, "critic interaction sum is " +
                                                       std::to_string(sum.rows()) + "x" +
                                                       std::to_string(sum.cols()) + ", expected " +
                                                       std::to_string(m) + "x" + std::to_string(m));
}

}  // namespace

template <class T>
void WideDeepCriticT<T>::accumulate_interaction(const T* params, const Eigen::Ref<const Mat>& obs,
                                                const Cache& cache, MatrixD& sum,
                                                InteractionScratch& scratch) const {
  const Index m = act_dim(), k = n_fm();
  check_interaction_sum(cache, sum, m);
  const Index layers = state_net_.num_layers();
  const Index batch = cache.state_net.out.back().cols();
  POSA_REQUIRE(obs.rows() == obs_dim() && obs.cols() == batch,
               "critic interaction statistic: the observations are not those of the last forward");
  // x(s), the output layer's input, and G = sum_s [x; 1] [x; 1]^T.
  const Eigen::Ref<const Mat> x =
      layers > 1 ? Eigen::Ref<const Mat>(cache.state_net.out[static_cast<size_t>(layers - 2)])
                 : obs;
  const Index h = x.rows();
  scratch.features.resize(h + 1, batch);
  scratch.features.topRows(h) = x.template cast<double>();
  scratch.features.row(h).setOnes();
  scratch.gram.setZero(h + 1, h + 1);
  scratch.gram.template selfadjointView<Eigen::Lower>().rankUpdate(scratch.features);
  // G is positive semi-definite; rounding may leave eigenvalues of order
  // -1e-16 ||G||, taken as 0.
  scratch.eigen.compute(scratch.gram);
  scratch.root = scratch.eigen.eigenvectors();
  for (Index c = 0; c <= h; ++c)
    scratch.root.col(c) *= std::sqrt(std::max(scratch.eigen.eigenvalues()[c], 0.0));
  // U_f = [W_f b_f] C, the rows of V's factor f in the output layer.
  const auto w = state_net_.weight(params, layers - 1);
  const auto b = state_net_.bias(params, layers - 1);
  scratch.factor.resize(m, h + 1);
  scratch.stacked.resize(m, k * (h + 1));
  for (Index f = 0; f < k; ++f) {
    const Index row = 1 + 2 * m + f * m;
    scratch.factor.leftCols(h) = w.middleRows(row, m).template cast<double>();
    scratch.factor.col(h) = b.segment(row, m).template cast<double>();
    scratch.stacked.middleCols(f * (h + 1), h + 1).noalias() = scratch.factor * scratch.root;
  }
  const double beta1 = static_cast<double>(params[num_params() - 2]);
  sum.template selfadjointView<Eigen::Lower>().rankUpdate(scratch.stacked, beta1);
  for (Index j = 1; j < m; ++j)
    for (Index i = 0; i < j; ++i) sum(i, j) = sum(j, i);
}

template <class T>
void WideDeepCriticT<T>::accumulate_abs_interaction(const Cache& cache, MatrixD& sum) const {
  const Index m = act_dim(), k = n_fm();
  check_interaction_sum(cache, sum, m);
  const Mat& heads = cache.state_net.out.back();
  for (Index b = 0; b < heads.cols(); ++b) {
    const T* v = heads.col(b).data() + 1 + 2 * m;
    for (Index j = 0; j < m; ++j) {
      for (Index i = j + 1; i < m; ++i) {
        double dot = 0.0;
        for (Index f = 0; f < k; ++f)
          dot += static_cast<double>(v[f * m + i]) * static_cast<double>(v[f * m + j]);
        sum(i, j) += std::abs(dot);
        sum(j, i) += std::abs(dot);
      }
    }
  }
}

template <class T>
void WideDeepCriticT<T>::save(io::ByteWriter& out, const T* params) const {
  out.put<std::int64_t>(obs_dim());
  out.put<std::int64_t>(act_dim());
  out.put<std::int64_t>(n_fm());
  put_sizes(out, config_.state_hidden);
  put_sizes(out, config_.deep_hidden);
  out.put<std::int32_t>(static_cast<std::int32_t>(config_.activation));
  state_net_.save(out, params);
  deep_net_.save(out, params + state_net_.num_params());
  out.put_matrix(Eigen::Map<const Vec>(params + num_params() - 2, 2));
}

template <class T>
void WideDeepCriticT<T>::load(io::ByteReader& in, T* params) const {
  check_size(in, obs_dim(), "observation size");
  check_size(in, act_dim(), "action size");
  check_size(in, n_fm(), "factorization size (n_fm)");
  check_sizes(in, config_.state_hidden, "state network");
  check_sizes(in, config_.deep_hidden, "deep network");
  const auto act = in.get<std::int32_t>();
  POSA_REQUIRE(act == static_cast<std::int32_t>(config_.activation),
               in.what() + ": critic activation " + activation_text(act) + ", expected " +
                   nn::activation_name(config_.activation));
  // Into a copy first: a failure half-way must leave params untouched.
  Vec loaded(num_params());
  state_net_.load(in, loaded.data());
  deep_net_.load(in, loaded.data() + state_net_.num_params());
  loaded.tail(2) = in.get_matrix<T>(2, 1, "critic beta");
  Eigen::Map<Vec>(params, num_params()) = loaded;
}

template class WideDeepCriticT<float>;
template class WideDeepCriticT<double>;

// --- fitting -----------------------------------------------------------------

CriticFitter::CriticFitter(const WideDeepCritic& critic, CriticFitConfig config)
    : critic_(critic), config_(config), grad_(Vector::Zero(critic.num_params())) {
  for (auto& shard : shards_) shard.grad.setZero(critic.num_params());
  shard_job_ = [this](int s) { run_shard(s); };
  POSA_REQUIRE(config.epochs > 0,
               "critic fit epochs must be positive, got " + std::to_string(config.epochs));
  POSA_REQUIRE(config.minibatches > 0, "critic fit minibatches must be positive, got " +
                                           std::to_string(config.minibatches));
  POSA_REQUIRE(std::isfinite(config.learning_rate) && config.learning_rate >= 0,
               "critic fit learning rate must be finite and non-negative");
}

namespace {

void check_fit_data(const WideDeepCritic& critic, const Vector& params,
                    const Eigen::Ref<const Matrix>& obs, const Eigen::Ref<const Matrix>& act,
                    const Eigen::Ref<const Vector>& target) {
  POSA_REQUIRE(params.size() == critic.num_params(),
               "critic fit: " + std::to_string(params.size()) + " parameters, expected " +
                   std::to_string(critic.num_params()));
  POSA_REQUIRE(obs.rows() == critic.obs_dim() && act.rows() == critic.act_dim(),
               "critic fit: observation/action rows " + std::to_string(obs.rows()) + "/" +
                   std::to_string(act.rows()) + ", expected " + std::to_string(critic.obs_dim()) +
                   "/" + std::to_string(critic.act_dim()));
  POSA_REQUIRE(act.cols() == obs.cols() && target.size() == obs.cols(),
               "critic fit: " + std::to_string(obs.cols()) + " observations, " +
                   std::to_string(act.cols()) + " actions and " + std::to_string(target.size()) +
                   " targets");
}

}  // namespace

void CriticFitter::run_shard(int s) {
  Shard& sh = shards_[static_cast<size_t>(s)];
  const Index cols = sh.obs.cols();
  sh.sq_sum = 0.0;
  sh.grad.setZero();
  if (cols == 0) return;
  for (Index j = 0; j < cols; ++j) {
    const Index i = perm_[static_cast<size_t>(current_k_ * mb_ + sh.begin + j)];
    sh.obs.col(j) = obs_->col(i);
    sh.act.col(j) = act_->col(i);
    sh.target[j] = (*target_)[i];
  }
  sh.grad_q = critic_.forward(params_, sh.obs, sh.act, sh.cache) - sh.target;
  sh.sq_sum = sh.grad_q.cast<double>().squaredNorm();
  if (forward_only_) return;
  sh.grad_q *= grad_scale_;
  critic_.backward(params_, sh.obs, sh.act, sh.cache, sh.grad_q, sh.grad.data(), nullptr);
}

void CriticFitter::begin_fit(const Vector& params, const Eigen::Ref<const Matrix>& obs,
                             const Eigen::Ref<const Matrix>& act,
                             const Eigen::Ref<const Vector>& target) {
  check_fit_data(critic_, params, obs, act, target);
  const Index batch = obs.cols();
  POSA_REQUIRE(batch >= config_.minibatches,
               "critic fit: " + std::to_string(batch) + " samples cannot fill " +
                   std::to_string(config_.minibatches) + " minibatches");
  mb_ = batch / config_.minibatches;
  for (int s = 0; s < kShards; ++s) {
    Shard& sh = shards_[static_cast<size_t>(s)];
    sh.begin = mb_ * s / kShards;
    const Index cols = mb_ * (s + 1) / kShards - sh.begin;
    sh.obs.resize(critic_.obs_dim(), cols);
    sh.act.resize(critic_.act_dim(), cols);
    sh.target.resize(cols);
    sh.grad_q.resize(cols);
  }
  perm_.resize(static_cast<size_t>(batch));
  std::iota(perm_.begin(), perm_.end(), Index{0});
  params_ = params.data();
  obs_ = &obs;
  act_ = &act;
  target_ = &target;
  // Loss = mean over the minibatch of (Q - target)^2, without a factor 1/2,
  // so the reported figure is the loss being minimised.
  grad_scale_ = static_cast<Scalar>(2.0 / static_cast<double>(mb_));
}

double CriticFitter::run_shards(int k) {
  current_k_ = k;
  if (pool_ != nullptr) {
    pool_->run(kShards, shard_job_);
  } else {
    for (int s = 0; s < kShards; ++s) run_shard(s);
  }
  double sq = 0.0;
  for (const Shard& sh : shards_) sq += sh.sq_sum;
  return sq;
}

double CriticFitter::mean_minibatch_mse(const Vector& params) {
  params_ = params.data();
  forward_only_ = true;
  double sum = 0.0;
  for (int k = 0; k < config_.minibatches; ++k) sum += run_shards(k) / static_cast<double>(mb_);
  forward_only_ = false;
  return sum / config_.minibatches;
}

double CriticFitter::run_epoch(Vector& params, nn::Adam& adam, Rng& rng) {
  shuffle(perm_, rng);
  double sum = 0.0;
  for (int k = 0; k < config_.minibatches; ++k) {
    sum += run_shards(k) / static_cast<double>(mb_);
    grad_ = shards_[0].grad;
    for (int s = 1; s < kShards; ++s) grad_ += shards_[static_cast<size_t>(s)].grad;
    if (comm_ != nullptr && comm_->size() > 1) {
      // Every rank's minibatch has mb_ samples: the mean of the ranks'
      // gradients is the gradient of their union.
      comm_->sum(grad_.data(), grad_.size());
      grad_ *= static_cast<Scalar>(1.0 / comm_->size());
    }
    if (config_.max_grad_norm > 0) nn::clip_global_norm({&grad_}, config_.max_grad_norm);
    adam.step(params, grad_, config_.learning_rate);
  }
  return sum / config_.minibatches;
}

void CriticFitter::end_fit(const Vector& params, double loss) {
  obs_ = nullptr;
  act_ = nullptr;
  target_ = nullptr;
  POSA_REQUIRE(std::isfinite(loss) && params.allFinite(),
               "critic fit diverged (non-finite loss or parameters)");
}

double CriticFitter::fit(Vector& params, nn::Adam& adam, const Eigen::Ref<const Matrix>& obs,
                         const Eigen::Ref<const Matrix>& act,
                         const Eigen::Ref<const Vector>& target, Rng& rng) {
  begin_fit(params, obs, act, target);
  double last_epoch = 0.0;
  for (int epoch = 0; epoch < config_.epochs; ++epoch) last_epoch = run_epoch(params, adam, rng);
  end_fit(params, last_epoch);
  return last_epoch;
}

double CriticFitter::holdout_mse(const Vector& params, const Eigen::Ref<const Matrix>& obs,
                                 const Eigen::Ref<const Matrix>& act,
                                 const Eigen::Ref<const Vector>& target) {
  double v[2] = {0.0, static_cast<double>(obs.cols())};
  if (obs.cols() > 0) {
    const auto& q = critic_.forward(params.data(), obs, act, holdout_cache_);
    v[0] = (q - target.transpose()).cast<double>().squaredNorm();
  }
  if (comm_ != nullptr && comm_->size() > 1) comm_->sum(v, 2);
  POSA_REQUIRE(v[1] > 0, "critic fit: the held-out set is empty");
  return v[0] / v[1];
}

CriticFitResult CriticFitter::fit_early_stopping(
    Vector& params, nn::Adam& adam, const Eigen::Ref<const Matrix>& obs,
    const Eigen::Ref<const Matrix>& act, const Eigen::Ref<const Vector>& target,
    const Eigen::Ref<const Matrix>& hold_obs, const Eigen::Ref<const Matrix>& hold_act,
    const Eigen::Ref<const Vector>& hold_target, Rng& rng) {
  check_fit_data(critic_, params, hold_obs, hold_act, hold_target);
  CriticFitResult result;
  result.holdout_mse = holdout_mse(params, hold_obs, hold_act, hold_target);
  begin_fit(params, obs, act, target);
  result.loss = std::nan("");
  best_params_ = params;
  for (int epoch = 0; epoch < config_.epochs; ++epoch) {
    const double loss = run_epoch(params, adam, rng);
    const double held = holdout_mse(params, hold_obs, hold_act, hold_target);
    if (!(held < result.holdout_mse)) break;
    result = {loss, epoch + 1, held};
    best_params_ = params;
  }
  params = best_params_;
  // No epoch kept: the training error is that of the parameters it started
  // from, measured like an epoch's (over the last order's minibatches, on
  // the minibatch buffers, which are already sized).
  if (result.epochs == 0) result.loss = mean_minibatch_mse(params);
  end_fit(params, result.loss);
  return result;
}

double CriticFitter::mse(const Vector& params, const Eigen::Ref<const Matrix>& obs,
                         const Eigen::Ref<const Matrix>& act,
                         const Eigen::Ref<const Vector>& target) {
  check_fit_data(critic_, params, obs, act, target);
  POSA_REQUIRE(obs.cols() > 0, "critic mse of an empty batch");
  const auto& q = critic_.forward(params.data(), obs, act, eval_cache_);
  return (q - target.transpose()).cast<double>().squaredNorm() / static_cast<double>(obs.cols());
}

}  // namespace posa::critic
