#include "reacher.hpp"

#include <cmath>
#include <memory>
#include <numbers>
#include <posa/core/error.hpp>
#include <posa/core/rng.hpp>
#include <posa/env/registry.hpp>
#include <posa/io/bytes.hpp>

namespace reacher {
namespace {

constexpr double kL1 = 1.0, kL2 = 1.0, kM1 = 1.0, kM2 = 1.0, kDamping = 0.1;
constexpr double kDt = 0.01;
constexpr int kSubsteps = 5;
constexpr double kLc1 = kL1 / 2, kLc2 = kL2 / 2;
constexpr double kI1 = kM1 * kL1 * kL1 / 12, kI2 = kM2 * kL2 * kL2 / 12;
constexpr double kA = kI1 + kI2 + kM1 * kLc1 * kLc1 + kM2 * (kL1 * kL1 + kLc2 * kLc2);
constexpr double kD = kI2 + kM2 * kLc2 * kLc2;
constexpr double kE = kM2 * kL1 * kLc2;

}  // namespace

TwoLinkReacher::TwoLinkReacher()
    : low_(posa::VectorD::Constant(2, -1.0)), high_(posa::VectorD::Constant(2, 1.0)) {}

void TwoLinkReacher::reset(std::uint64_t seed, std::span<double> obs) {
  posa::Rng rng(seed, 0);
  for (int i = 0; i < 2; ++i) {
    q_[i] = rng.uniform(-0.1, 0.1);
    dq_[i] = rng.uniform(-0.005, 0.005);
  }
  const double radius = rng.uniform(0.3, kL1 + kL2 - 0.1);
  const double angle = rng.uniform(-std::numbers::pi, std::numbers::pi);
  target_[0] = radius * std::cos(angle);
  target_[1] = radius * std::sin(angle);
  steps_ = 0;
  observe(obs);
}

// One semi-implicit Euler substep of the manipulator equation.
void TwoLinkReacher::substep(const double tau[2]) {
  const double c2 = std::cos(q_[1]), s2 = std::sin(q_[1]);
  const double m11 = kA + 2 * kE * c2, m12 = kD + kE * c2, m22 = kD;
  const double h = kE * s2;
  const double f1 = tau[0] + h * dq_[1] * (2 * dq_[0] + dq_[1]) - kDamping * dq_[0];
  const double f2 = tau[1] - h * dq_[0] * dq_[0] - kDamping * dq_[1];
  const double det = m11 * m22 - m12 * m12;
  const double ddq1 = (m22 * f1 - m12 * f2) / det;
  const double ddq2 = (m11 * f2 - m12 * f1) / det;
  dq_[0] += kDt * ddq1;
  dq_[1] += kDt * ddq2;
  q_[0] += kDt * dq_[0];
  q_[1] += kDt * dq_[1];
}

posa::env::StepResult TwoLinkReacher::step(std::span<const double> action, std::span<double> obs) {
  double tau[2];
  posa::env::validate_and_clip(*this, action, tau);
  for (int k = 0; k < kSubsteps; ++k) substep(tau);
  ++steps_;
  double x = 0, y = 0;
  fingertip(x, y);
  posa::env::StepResult r;
  r.reward =
      -std::hypot(x - target_[0], y - target_[1]) - 0.01 * (tau[0] * tau[0] + tau[1] * tau[1]);
  r.truncated = steps_ >= horizon();
  observe(obs);
  return r;
}

void TwoLinkReacher::fingertip(double& x, double& y) const {
  x = kL1 * std::cos(q_[0]) + kL2 * std::cos(q_[0] + q_[1]);
  y = kL1 * std::sin(q_[0]) + kL2 * std::sin(q_[0] + q_[1]);
}

void TwoLinkReacher::observe(std::span<double> obs) const {
  double x = 0, y = 0;
  fingertip(x, y);
  const double values[10] = {std::cos(q_[0]), std::sin(q_[0]), std::cos(q_[1]), std::sin(q_[1]),
                             dq_[0],          dq_[1],          target_[0],      target_[1],
                             x - target_[0],  y - target_[1]};
  std::copy(values, values + 10, obs.begin());
}

void TwoLinkReacher::save_state(posa::io::ByteWriter& out) const {
  for (double v : {q_[0], q_[1], dq_[0], dq_[1], target_[0], target_[1]}) out.put(v);
  out.put(steps_);
}

void TwoLinkReacher::load_state(posa::io::ByteReader& in) {
  for (double* v : {&q_[0], &q_[1], &dq_[0], &dq_[1], &target_[0], &target_[1]})
    *v = in.get<double>();
  steps_ = in.get<int>();
}

void register_reacher() {
  posa::env::register_env("TwoLinkReacher-v0", "planar two-link arm reaching a target (example)",
                          [](const posa::env::EnvArgs& args) -> std::unique_ptr<posa::env::Env> {
                            if (!args.empty())
                              throw posa::Error("TwoLinkReacher-v0 takes no options (got '" +
                                                args.begin()->first + "')");
                            return std::make_unique<TwoLinkReacher>();
                          });
}

}  // namespace reacher
