#pragma once
// Adam (Kingma & Ba 2015) with bias correction over one flat parameter
// vector, and global gradient-norm clipping across several vectors.

#include <initializer_list>
#include <vector>

#include "posa/core/types.hpp"

namespace posa::io {
class ByteWriter;
class ByteReader;
}  // namespace posa::io

namespace posa::nn {

class ParamSpans;

struct AdamConfig {
  double beta1 = 0.9;
  double beta2 = 0.999;
  double epsilon = 1e-5;  // PPO implementations use 1e-5, not Adam's 1e-8
  // L2 penalty folded into the gradient (grad += weight_decay * param)
  // before the moment updates, as classic Adam does.
  double weight_decay = 0.0;
};

class Adam {
 public:
  Adam(Index num_params, AdamConfig config = {});

  // One update of `params` with gradient `grad` at learning rate `lr`.
  void step(Eigen::Ref<Vector> params, const Eigen::Ref<const Vector>& grad, double lr);
  // The same update of the entries in `live` only (nn/param_spans.hpp):
  // the others keep their values and moments, as the whole-vector step
  // leaves them when they and their gradients are zero.
  void step(Eigen::Ref<Vector> params, const Eigen::Ref<const Vector>& grad, double lr,
            const ParamSpans& live);

  [[nodiscard]] const AdamConfig& config() const { return config_; }
  [[nodiscard]] long steps() const { return t_; }
  [[nodiscard]] const Vector& first_moment() const { return m_; }
  [[nodiscard]] const Vector& second_moment() const { return v_; }

  // The state as a whole, for an owner that keeps it in another layout:
  // moments of one size (the optimiser's new size), step count t >= 0.
  void set_state(long t, Vector first_moment, Vector second_moment);
  // The moments follow their parameters to a new layout: entry p of the
  // new moments is entry from[p] of the old ones, or zero when from[p] < 0.
  void remap(const std::vector<Index>& from);

  void save(io::ByteWriter& out) const;
  void load(io::ByteReader& in);

 private:
  AdamConfig config_;
  Vector m_;
  Vector v_;
  long t_ = 0;
};

// Euclidean norm of the concatenation of `grads`.
double global_norm(std::initializer_list<const Vector*> grads);

// The factor clip_global_norm scales by: max_norm / (norm + 1e-6) when
// norm exceeds max_norm, else 1.
Scalar clip_factor(double norm, double max_norm);

// Scales every vector in `grads` by one factor so that their joint norm is
// at most `max_norm` (no-op below it). Returns the norm before clipping.
double clip_global_norm(std::initializer_list<Vector*> grads, double max_norm);

}  // namespace posa::nn
