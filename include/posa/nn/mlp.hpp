#pragma once
// A multilayer perceptron over batches (features x batch), with explicit
// backward passes. Parameters live in one flat vector so that optimisers,
// gradient clipping and checkpoints see a single contiguous view.

#include <string>
#include <vector>

#include "posa/core/enum_names.hpp"
#include "posa/core/rng.hpp"
#include "posa/core/types.hpp"

namespace posa::io {
class ByteWriter;
class ByteReader;
}  // namespace posa::io

namespace posa::nn {

class ParamSpans;

enum class Activation { kTanh, kRelu };

// Parses "tanh" or "relu"; anything else is an Error naming the choices.
Activation parse_activation(const std::string& name);
const char* activation_name(Activation a);
std::span<const NamedValue<Activation>> all_names(Activation);

// The architecture of a multilayer perceptron. It holds no parameters: every
// operation takes a pointer to a flat parameter block of num_params()
// values, so a model can keep several networks and its other parameters in
// one contiguous vector (one optimiser, one clip, one checkpoint entry),
// and an old-policy snapshot is a plain copy of that vector.
//
// Layout of the flat block: per layer, the weight (out x in, column-major)
// followed by the bias.
template <class T>
class MlpT {
 public:
  using Mat = MatrixT<T>;
  using Vec = VectorT<T>;

  // Intermediate results of one forward pass, kept for backward. Reusing one
  // Cache for batches of the same size allocates nothing after the first.
  struct Cache {
    std::vector<Mat>
        out;  // out[l]: output of layer l (post-activation; last is the network output)
    std::vector<Mat> delta;  // scratch for backward
    // kept[l]: a sparse layer's kept weights (see use_mask), gathered from
    // the parameters by the forward pass and read again by backward.
    std::vector<Vec> kept;
    Vec kept_grad;  // backward's scratch: one sparse layer's kept-weight gradient
  };

  // `hidden` may be empty (a single affine layer). Activation applies to
  // hidden layers only; the output layer is affine.
  MlpT(Index input_size, std::vector<Index> hidden, Index output_size,
       Activation activation = Activation::kTanh);

  [[nodiscard]] Index input_size() const { return sizes_.front(); }
  [[nodiscard]] Index output_size() const { return sizes_.back(); }
  [[nodiscard]] Index num_layers() const { return static_cast<Index>(sizes_.size()) - 1; }
  [[nodiscard]] const std::vector<Index>& layer_sizes() const { return sizes_; }
  [[nodiscard]] Activation activation() const { return activation_; }
  [[nodiscard]] Index num_params() const { return num_params_; }

  // Views of layer l's weight (out x in) and bias inside a parameter block.
  Eigen::Map<Mat> weight(T* params, Index l) const;
  Eigen::Map<const Mat> weight(const T* params, Index l) const;
  Eigen::Map<Vec> bias(T* params, Index l) const;
  Eigen::Map<const Vec> bias(const T* params, Index l) const;

  // Orthogonal weights scaled by `hidden_gain` (hidden layers) and
  // `output_gain` (last layer), zero biases: the PPO convention.
  void init_orthogonal(T* params, Rng& rng, T hidden_gain, T output_gain) const;

  // Forward pass of `x` (input_size x batch). Returns the output, which
  // lives in `cache` until the next forward with that cache.
  const Mat& forward(const T* params, const Eigen::Ref<const Mat>& x, Cache& cache) const;

  // The forward pass from the first layer's pre-activation `pre` (W_0 x +
  // b_0, sizes[1] x batch), for a caller that changed some inputs and
  // updated the pre-activation by their columns of W_0 alone. Returns the
  // output, as forward(). backward() does not apply to it.
  const Mat& forward_from_pre_activation(const T* params, const Eigen::Ref<const Mat>& pre,
                                         Cache& cache) const;
  // Backward pass for the forward pass recorded in `cache` on input `x`.
  // `grad_out` is dLoss/dOutput (output_size x batch). Parameter gradients
  // are ADDED to `grad_params` (num_params() values). If `grad_input` is not
  // null it receives dLoss/dx (input_size x batch).
  void backward(const T* params, const Eigen::Ref<const Mat>& x, Cache& cache,
                const Eigen::Ref<const Mat>& grad_out, T* grad_params,
                Mat* grad_input = nullptr) const;

  // A masked network (docs/ESTIMATORS.md, "The factored policy"): `mask`
  // holds num_params() values in the parameters' layout, nonzero for a
  // weight the network keeps and 0 for one that is always zero. A layer
  // that keeps at most kSparseShare of its weights is from then on computed
  // from its kept weights alone, forward and backward, in O(kept x batch);
  // the other layers stay dense products, which read the zeros. The
  // dropped weights must be zero in every parameter block passed (the
  // factored policy keeps them so); a sparse layer's backward adds nothing
  // to their gradients. The biases are never masked.
  void use_mask(const Vec& mask);
  [[nodiscard]] bool sparse(Index l) const {
    return !sparse_.empty() && !sparse_[static_cast<size_t>(l)].row_start.empty();
  }
  // A sparse layer's products visit each kept weight once a sample with an
  // indexed load, about 40 times slower a weight than a dense product of
  // the same layer, which runs at matrix-product speed over all of them.
  // Measured (bench_mlp.cpp, BM_FactoredMean, forward and backward of 64
  // samples): the factored policy of 20 agents, hidden 64 (5% of the
  // weights kept), 38 us dense and 81 us sparse; 100 agents, hidden 100
  // (1%), 211 and 118 us; 500 agents, hidden 500 (0.2%), 5.7 ms and 0.61 ms.
  static constexpr double kSparseShare = 0.025;
  // Appends to `live` the parameters that can be nonzero, each shifted by
  // `offset` (the network's place in its owner's vector): every dense
  // layer whole, a sparse layer's kept weights and its bias.
  void add_live_spans(Index offset, ParamSpans& live) const;

  // Architecture and parameters; load() checks that the architecture matches.
  void save(io::ByteWriter& out, const T* params) const;
  void load(io::ByteReader& in, T* params) const;

 private:
  void prepare(Cache& cache) const;
  // Layers from the first one's activation on; cache.out[0] holds its
  // pre-activation.
  const Mat& forward_rest(const T* params, Cache& cache) const;
  // h = W_l in + b_l (h: sizes[l + 1] x batch), dense or sparse.
  void affine(const T* params, Index l, const Eigen::Ref<const Mat>& in, Mat& h,
              Cache& cache) const;
  // A sparse layer's backward: its kept weights' gradients added to
  // grad_w (the layer's weight block of the gradient) and, if grad_in is
  // not null, W_l^T d into it.
  void sparse_backward(Index l, const Eigen::Ref<const Mat>& in, const Eigen::Ref<const Mat>& d,
                       Cache& cache, T* grad_w, Mat* grad_in) const;

  // A layer's kept weights, by output row: row r's are row_start[r] ..
  // row_start[r + 1] - 1, each with its input (col) and its index in the
  // layer's column-major weight (at). Empty row_start: a dense layer.
  struct SparseLayer {
    std::vector<Index> row_start, col, at;
  };

  std::vector<Index> sizes_;
  std::vector<Index> offsets_;
  Activation activation_;
  Index num_params_ = 0;
  std::vector<SparseLayer> sparse_;  // per layer once use_mask is called; empty before
};

using Mlp = MlpT<Scalar>;

}  // namespace posa::nn
