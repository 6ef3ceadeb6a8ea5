#include "posa/nn/adam.hpp"

#include <algorithm>
#include <cmath>

#include "posa/core/error.hpp"
#include "posa/io/bytes.hpp"
#include "posa/nn/param_spans.hpp"

namespace posa::nn {

Adam::Adam(Index num_params, AdamConfig config)
    : config_(config), m_(Vector::Zero(num_params)), v_(Vector::Zero(num_params)) {
  POSA_REQUIRE(config.beta1 >= 0 && config.beta1 < 1 && config.beta2 >= 0 && config.beta2 < 1,
               "Adam betas must lie in [0, 1)");
  POSA_REQUIRE(config.epsilon > 0, "Adam epsilon must be positive");
  POSA_REQUIRE(config.weight_decay >= 0, "weight decay must be non-negative");
}

namespace {

// One Adam step of entries [begin, begin + n) of params, its moments' and
// grad's, with the bias-corrected step size and epsilon of step t.
struct AdamStep {
  Scalar b1, b2, one_minus_b1, one_minus_b2, wd, step, sqrt_c2, eps;

  void apply(Vector& m_all, Vector& v_all, Eigen::Ref<Vector>& params,
             const Eigen::Ref<const Vector>& grad, Index begin, Index n) const {
    // Array expressions, so that Eigen vectorises the square root and the
    // division (a scalar loop with std::sqrt does not vectorise: errno), in
    // chunks that stay in the L1 cache between the three statements: over
    // whole vectors each statement streamed its operands from memory again.
    constexpr Index kChunk = 1024;
    for (Index at = begin; at < begin + n; at += kChunk) {
      const Index w = std::min(kChunk, begin + n - at);
      auto m = m_all.segment(at, w).array();
      auto v = v_all.segment(at, w).array();
      auto p = params.segment(at, w).array();
      const auto g = grad.segment(at, w).array() + wd * p;
      m = b1 * m + one_minus_b1 * g;
      v = b2 * v + one_minus_b2 * g.square();
      p -= step * m / (v.sqrt() / sqrt_c2 + eps);
    }
  }
};

AdamStep next_step(const AdamConfig& config, long t, double lr) {
  // 1 - beta in double: 1 - float(0.999) is 1.3e-5 away from 0.001 in
  // relative terms, which would bias the second moment by that much.
  // Bias correction folded into the step size and epsilon, as in Kingma &
  // Ba, Sec. 2.
  const double c1 = 1.0 - std::pow(config.beta1, static_cast<double>(t));
  const double c2 = 1.0 - std::pow(config.beta2, static_cast<double>(t));
  return {static_cast<Scalar>(config.beta1),        static_cast<Scalar>(config.beta2),
          static_cast<Scalar>(1.0 - config.beta1),  static_cast<Scalar>(1.0 - config.beta2),
          static_cast<Scalar>(config.weight_decay), static_cast<Scalar>(lr / c1),
          static_cast<Scalar>(std::sqrt(c2)),       static_cast<Scalar>(config.epsilon)};
}

}  // namespace

void Adam::step(Eigen::Ref<Vector> params, const Eigen::Ref<const Vector>& grad, double lr) {
  POSA_REQUIRE(params.size() == m_.size() && grad.size() == m_.size(),
               "Adam: parameter or gradient size differs from the optimiser's");
  ++t_;
  next_step(config_, t_, lr).apply(m_, v_, params, grad, 0, m_.size());
}

void Adam::step(Eigen::Ref<Vector> params, const Eigen::Ref<const Vector>& grad, double lr,
                const ParamSpans& live) {
  POSA_REQUIRE(params.size() == m_.size() && grad.size() == m_.size(),
               "Adam: parameter or gradient size differs from the optimiser's");
  POSA_REQUIRE(live.end() <= m_.size(), "Adam: a parameter span reaches past the parameters");
  ++t_;
  const AdamStep s = next_step(config_, t_, lr);
  for (const Span& span : live.spans()) s.apply(m_, v_, params, grad, span.begin, span.size);
}

void Adam::set_state(long t, Vector first_moment, Vector second_moment) {
  POSA_REQUIRE(t >= 0, "Adam: negative step count");
  POSA_REQUIRE(first_moment.size() == second_moment.size(), "Adam: the two moments differ in size");
  t_ = t;
  m_ = std::move(first_moment);
  v_ = std::move(second_moment);
}

void Adam::remap(const std::vector<Index>& from) {
  Vector m = Vector::Zero(static_cast<Index>(from.size()));
  Vector v = Vector::Zero(m.size());
  for (Index p = 0; p < m.size(); ++p) {
    const Index q = from[static_cast<size_t>(p)];
    POSA_REQUIRE(q < m_.size(), "Adam: a moved parameter comes from outside the optimiser");
    if (q < 0) continue;
    m[p] = m_[q];
    v[p] = v_[q];
  }
  m_ = std::move(m);
  v_ = std::move(v);
}

void Adam::save(io::ByteWriter& out) const {
  out.put<std::int64_t>(t_);
  out.put_matrix(m_);
  out.put_matrix(v_);
}

void Adam::load(io::ByteReader& in) {
  const auto t = in.get<std::int64_t>();
  POSA_REQUIRE(t >= 0, in.what() + ": negative optimiser step count");
  Vector m = in.get_matrix<Scalar>(m_.size(), 1, "Adam first moment");
  Vector v = in.get_matrix<Scalar>(v_.size(), 1, "Adam second moment");
  t_ = t;
  m_ = std::move(m);
  v_ = std::move(v);
}

namespace {

// Accumulated in double without temporaries: this runs every minibatch.
template <class Range>
double joint_norm(const Range& grads) {
  double sum = 0.0;
  for (const Vector* g : grads) sum += g->template cast<double>().squaredNorm();
  return std::sqrt(sum);
}

}  // namespace

double global_norm(std::initializer_list<const Vector*> grads) {
  return joint_norm(grads);
}

Scalar clip_factor(double norm, double max_norm) {
  // The 1e-6 matches the common PyTorch clip_grad_norm_ convention.
  return norm > max_norm ? static_cast<Scalar>(max_norm / (norm + 1e-6)) : Scalar(1);
}

double clip_global_norm(std::initializer_list<Vector*> grads, double max_norm) {
  const double norm = joint_norm(grads);
  if (norm > max_norm) {
    const Scalar scale = clip_factor(norm, max_norm);
    for (Vector* g : grads) *g *= scale;
  }
  return norm;
}

}  // namespace posa::nn
