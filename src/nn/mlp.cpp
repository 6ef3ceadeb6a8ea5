#include "posa/nn/mlp.hpp"

#include <algorithm>
#include <string>

#include "posa/core/error.hpp"
#include "posa/io/bytes.hpp"
#include "posa/nn/init.hpp"
#include "posa/nn/param_spans.hpp"

namespace posa::nn {

constexpr NamedValue<Activation> kActivations[] = {{Activation::kTanh, "tanh"},
                                                   {Activation::kRelu, "relu"}};
POSA_DEFINE_ENUM_NAMES(Activation, kActivations, "activation", parse_activation, activation_name)

template <class T>
MlpT<T>::MlpT(Index input_size, std::vector<Index> hidden, Index output_size, Activation activation)
    : activation_(activation) {
  POSA_REQUIRE(input_size > 0 && output_size > 0,
               "network input and output sizes must be positive");
  sizes_.push_back(input_size);
  for (Index h : hidden) {
    POSA_REQUIRE(h > 0, "hidden layer sizes must be positive, got " + std::to_string(h));
    sizes_.push_back(h);
  }
  sizes_.push_back(output_size);
  Index total = 0;
  for (Index l = 0; l < num_layers(); ++l) {
    offsets_.push_back(total);
    total += sizes_[l + 1] * sizes_[l] + sizes_[l + 1];
  }
  num_params_ = total;
}

template <class T>
Eigen::Map<typename MlpT<T>::Mat> MlpT<T>::weight(T* params, Index l) const {
  return {params + offsets_[l], sizes_[l + 1], sizes_[l]};
}
template <class T>
Eigen::Map<const typename MlpT<T>::Mat> MlpT<T>::weight(const T* params, Index l) const {
  return {params + offsets_[l], sizes_[l + 1], sizes_[l]};
}
template <class T>
Eigen::Map<typename MlpT<T>::Vec> MlpT<T>::bias(T* params, Index l) const {
  return {params + offsets_[l] + sizes_[l + 1] * sizes_[l], sizes_[l + 1]};
}
template <class T>
Eigen::Map<const typename MlpT<T>::Vec> MlpT<T>::bias(const T* params, Index l) const {
  return {params + offsets_[l] + sizes_[l + 1] * sizes_[l], sizes_[l + 1]};
}

template <class T>
void MlpT<T>::init_orthogonal(T* params, Rng& rng, T hidden_gain, T output_gain) const {
  for (Index l = 0; l < num_layers(); ++l) {
    const double gain = (l + 1 == num_layers()) ? output_gain : hidden_gain;
    weight(params, l) = orthogonal(sizes_[l + 1], sizes_[l], gain, rng).template cast<T>();
    bias(params, l).setZero();
  }
}

template <class T>
const typename MlpT<T>::Mat& MlpT<T>::forward(const T* params, const Eigen::Ref<const Mat>& x,
                                              Cache& cache) const {
  POSA_REQUIRE(x.rows() == input_size(), "network input has " + std::to_string(x.rows()) +
                                             " rows, expected " + std::to_string(input_size()));
  prepare(cache);
  affine(params, 0, x, cache.out[0], cache);
  return forward_rest(params, cache);
}

template <class T>
void MlpT<T>::affine(const T* params, Index l, const Eigen::Ref<const Mat>& in, Mat& h,
                     Cache& cache) const {
  h.resize(sizes_[l + 1], in.cols());
  // The bias first and the product added to it: `=` would zero h before
  // the product accumulates into it, and the bias would take another pass.
  h.colwise() = bias(params, l);
  if (!sparse(l)) {
    h.noalias() += weight(params, l) * in;
    return;
  }
  const SparseLayer& s = sparse_[static_cast<size_t>(l)];
  Vec& kept = cache.kept[static_cast<size_t>(l)];
  kept.resize(static_cast<Index>(s.at.size()));
  const T* w = params + offsets_[l];
  for (size_t k = 0; k < s.at.size(); ++k) kept[static_cast<Index>(k)] = w[s.at[k]];
  const Index rows = sizes_[l + 1];
  for (Index b = 0; b < in.cols(); ++b) {
    const T* x = in.col(b).data();
    T* y = h.col(b).data();
    for (Index r = 0; r < rows; ++r) {
      T sum = 0;
      for (Index k = s.row_start[static_cast<size_t>(r)];
           k < s.row_start[static_cast<size_t>(r) + 1]; ++k)
        sum += kept[k] * x[s.col[static_cast<size_t>(k)]];
      y[r] += sum;
    }
  }
}

template <class T>
void MlpT<T>::sparse_backward(Index l, const Eigen::Ref<const Mat>& in,
                              const Eigen::Ref<const Mat>& d, Cache& cache, T* grad_w,
                              Mat* grad_in) const {
  const SparseLayer& s = sparse_[static_cast<size_t>(l)];
  const Vec& kept = cache.kept[static_cast<size_t>(l)];
  Vec& g = cache.kept_grad;
  g.setZero(static_cast<Index>(s.at.size()));
  if (grad_in != nullptr) grad_in->setZero(sizes_[l], in.cols());
  const Index rows = sizes_[l + 1];
  for (Index b = 0; b < in.cols(); ++b) {
    const T* x = in.col(b).data();
    const T* db = d.col(b).data();
    T* xg = grad_in != nullptr ? grad_in->col(b).data() : nullptr;
    for (Index r = 0; r < rows; ++r) {
      const T dr = db[r];
      const Index k0 = s.row_start[static_cast<size_t>(r)],
                  k1 = s.row_start[static_cast<size_t>(r) + 1];
      for (Index k = k0; k < k1; ++k) g[k] += dr * x[s.col[static_cast<size_t>(k)]];
      if (xg != nullptr)
        for (Index k = k0; k < k1; ++k) xg[s.col[static_cast<size_t>(k)]] += kept[k] * dr;
    }
  }
  for (size_t k = 0; k < s.at.size(); ++k) grad_w[s.at[k]] += g[static_cast<Index>(k)];
}

template <class T>
void MlpT<T>::use_mask(const Vec& mask) {
  POSA_REQUIRE(mask.size() == num_params_, "network mask has " + std::to_string(mask.size()) +
                                               " values, expected " + std::to_string(num_params_));
  sparse_.assign(static_cast<size_t>(num_layers()), SparseLayer{});
  for (Index l = 0; l < num_layers(); ++l) {
    const auto m = weight(mask.data(), l);
    const auto kept = static_cast<double>((m.array() != T(0)).count());
    if (kept > kSparseShare * static_cast<double>(m.size())) continue;
    SparseLayer& s = sparse_[static_cast<size_t>(l)];
    s.row_start.assign(1, 0);
    for (Index r = 0; r < m.rows(); ++r) {
      for (Index c = 0; c < m.cols(); ++c) {
        if (m(r, c) == T(0)) continue;
        s.col.push_back(c);
        s.at.push_back(c * m.rows() + r);
      }
      s.row_start.push_back(static_cast<Index>(s.col.size()));
    }
  }
}

template <class T>
void MlpT<T>::add_live_spans(Index offset, ParamSpans& live) const {
  std::vector<Index> at;
  for (Index l = 0; l < num_layers(); ++l) {
    const Index begin = offset + offsets_[static_cast<size_t>(l)];
    const Index weights = sizes_[l + 1] * sizes_[l];
    if (!sparse(l)) {
      live.add(begin, weights + sizes_[l + 1]);
      continue;
    }
    at = sparse_[static_cast<size_t>(l)].at;
    std::sort(at.begin(), at.end());
    for (const Index a : at) live.add(begin + a, 1);
    live.add(begin + weights, sizes_[l + 1]);
  }
}

template <class T>
const typename MlpT<T>::Mat& MlpT<T>::forward_from_pre_activation(const T* params,
                                                                  const Eigen::Ref<const Mat>& pre,
                                                                  Cache& cache) const {
  POSA_REQUIRE(pre.rows() == sizes_[1], "first-layer pre-activation has " +
                                            std::to_string(pre.rows()) + " rows, expected " +
                                            std::to_string(sizes_[1]));
  prepare(cache);
  cache.out[0] = pre;
  return forward_rest(params, cache);
}

template <class T>
void MlpT<T>::prepare(Cache& cache) const {
  const auto layers = static_cast<size_t>(num_layers());
  cache.out.resize(layers);
  cache.delta.resize(layers);
  cache.kept.resize(layers);
}

template <class T>
const typename MlpT<T>::Mat& MlpT<T>::forward_rest(const T* params, Cache& cache) const {
  const auto layers = static_cast<size_t>(num_layers());
  for (size_t l = 0; l < layers; ++l) {
    Mat& h = cache.out[l];
    if (l > 0) affine(params, static_cast<Index>(l), cache.out[l - 1], h, cache);
    if (l + 1 < layers) {
      if (activation_ == Activation::kTanh) {
        h.array() = h.array().tanh();
      } else {
        h.array() = h.array().max(T(0));
      }
    }
  }
  return cache.out.back();
}

template <class T>
void MlpT<T>::backward(const T* params, const Eigen::Ref<const Mat>& x, Cache& cache,
                       const Eigen::Ref<const Mat>& grad_out, T* grad_params,
                       Mat* grad_input) const {
  const auto layers = static_cast<size_t>(num_layers());
  POSA_REQUIRE(cache.out.size() == layers && cache.out.back().cols() == x.cols(),
               "backward called without a matching forward pass");
  POSA_REQUIRE(grad_out.rows() == output_size() && grad_out.cols() == x.cols(),
               "output gradient has the wrong shape");
  // Layer l's parameter gradients and the gradient of its input, from d,
  // the gradient of its pre-activation.
  const auto layer = [&](size_t l, const Eigen::Ref<const Mat>& d) {
    const auto li = static_cast<Index>(l);
    Eigen::Map<Mat> gw(grad_params + offsets_[l], sizes_[l + 1], sizes_[l]);
    Eigen::Map<Vec> gb(grad_params + offsets_[l] + sizes_[l + 1] * sizes_[l], sizes_[l + 1]);
    gb.noalias() += d.rowwise().sum();
    if (sparse(li)) {
      Mat* grad_in = l > 0 ? &cache.delta[l - 1] : grad_input;
      sparse_backward(li, l == 0 ? x : Eigen::Ref<const Mat>(cache.out[l - 1]), d, cache,
                      grad_params + offsets_[l], grad_in);
      return;
    }
    if (l == 0) {
      gw.noalias() += d * x.transpose();
    } else {
      gw.noalias() += d * cache.out[l - 1].transpose();
    }
    if (l > 0) {
      cache.delta[l - 1].resize(sizes_[l], x.cols());
      cache.delta[l - 1].noalias() = weight(params, li).transpose() * d;
    } else if (grad_input != nullptr) {
      grad_input->resize(sizes_[0], x.cols());
      grad_input->noalias() = weight(params, 0).transpose() * d;
    }
  };
  // The output layer reads grad_out as it is (a copy of it would be the
  // size of the output, 10,001 rows for the critic at 1,000 dims).
  layer(layers - 1, grad_out);
  for (size_t l = layers - 1; l-- > 0;) {
    // cache.delta[l] holds W_{l+1}^T delta_{l+1}; apply the activation's derivative.
    Mat& delta = cache.delta[l];
    const auto& h = cache.out[l].array();
    if (activation_ == Activation::kTanh) {
      delta.array() *= (T(1) - h.square());
    } else {
      delta.array() *= (h > T(0)).template cast<T>();
    }
    layer(l, delta);
  }
}

template <class T>
void MlpT<T>::save(io::ByteWriter& out, const T* params) const {
  out.put<std::uint64_t>(sizes_.size());
  for (Index s : sizes_) out.put<std::int64_t>(s);
  out.put<std::int32_t>(static_cast<std::int32_t>(activation_));
  out.put_matrix(Eigen::Map<const Vec>(params, num_params_));
}

template <class T>
void MlpT<T>::load(io::ByteReader& in, T* params) const {
  const auto n = in.get<std::uint64_t>();
  POSA_REQUIRE(n == sizes_.size(), in.what() + ": network has " + std::to_string(n) +
                                       " layer sizes, expected " + std::to_string(sizes_.size()));
  for (Index s : sizes_) {
    const auto got = in.get<std::int64_t>();
    POSA_REQUIRE(got == s, in.what() + ": network layer size " + std::to_string(got) +
                               ", expected " + std::to_string(s));
  }
  const auto act = in.get<std::int32_t>();
  POSA_REQUIRE(act == static_cast<std::int32_t>(activation_),
               in.what() + ": network activation differs");
  Eigen::Map<Vec>(params, num_params_) = in.get_matrix<T>(num_params_, 1, "network parameters");
}

template class MlpT<float>;
template class MlpT<double>;

}  // namespace posa::nn
