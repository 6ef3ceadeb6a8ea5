#include "posa/nn/mlp.hpp"

#include <string>

#include "posa/core/error.hpp"
#include "posa/io/bytes.hpp"
#include "posa/nn/init.hpp"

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
  Mat& h = cache.out[0];
  h.resize(sizes_[1], x.cols());
  // The bias first and the product added to it: `=` would zero h before
  // the product accumulates into it, and the bias would take another pass.
  h.colwise() = bias(params, 0);
  h.noalias() += weight(params, 0) * x;
  return forward_rest(params, cache);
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
}

template <class T>
const typename MlpT<T>::Mat& MlpT<T>::forward_rest(const T* params, Cache& cache) const {
  const auto layers = static_cast<size_t>(num_layers());
  const Index batch = cache.out[0].cols();
  for (size_t l = 0; l < layers; ++l) {
    Mat& h = cache.out[l];
    if (l > 0) {
      h.resize(sizes_[l + 1], batch);
      h.colwise() = bias(params, static_cast<Index>(l));
      h.noalias() += weight(params, static_cast<Index>(l)) * cache.out[l - 1];
    }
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
    if (l == 0) {
      gw.noalias() += d * x.transpose();
    } else {
      gw.noalias() += d * cache.out[l - 1].transpose();
    }
    gb.noalias() += d.rowwise().sum();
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
