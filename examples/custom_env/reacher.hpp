#pragma once
// TwoLinkReacher-v0: a planar two-link arm, written from its equations of
// motion (no physics engine), that moves its fingertip to a target.
//
// The arm lies in a horizontal plane (no gravity); joint angles q = (q1, q2),
// q2 relative to the first link; link i has length l_i, mass m_i at its
// middle (lc_i = l_i / 2) and inertia I_i = m_i l_i^2 / 12 about it. The
// manipulator equation (e.g. Spong, Hutchinson & Vidyasagar, Robot Modeling
// and Control, the two-link planar arm)
//
//   M(q) q'' + c(q, q') + b q' = tau
//   M = [ a + 2 e cos q2   d + e cos q2 ]    a = I1 + I2 + m1 lc1^2 + m2 (l1^2 + lc2^2)
//       [ d + e cos q2     d            ]    d = I2 + m2 lc2^2,  e = m2 l1 lc2
//   c = ( -e sin q2 q2' (2 q1' + q2'),  e sin q2 q1'^2 )
//
// is integrated with semi-implicit Euler (q' first, then q) in 5 substeps
// of 10 ms per step. Actions are the joint torques in [-1, 1].
//
// Observation (10): cos q1, sin q1, cos q2, sin q2, q1', q2', the target
// (x, y) and fingertip - target. Reward: -|fingertip - target| -
// 0.01 |tau|^2. The episode never terminates; it is truncated after 200
// steps. Reset: q, q' small and uniform, the target uniform in the
// reachable annulus.

#include <posa/env/env.hpp>

namespace reacher {

class TwoLinkReacher final : public posa::env::Env {
 public:
  TwoLinkReacher();

  [[nodiscard]] std::string id() const override { return "TwoLinkReacher-v0"; }
  [[nodiscard]] posa::Index obs_dim() const override { return 10; }
  [[nodiscard]] posa::Index act_dim() const override { return 2; }
  [[nodiscard]] const posa::VectorD& action_low() const override { return low_; }
  [[nodiscard]] const posa::VectorD& action_high() const override { return high_; }
  [[nodiscard]] int horizon() const override { return 200; }

  void reset(std::uint64_t seed, std::span<double> obs) override;
  posa::env::StepResult step(std::span<const double> action, std::span<double> obs) override;
  [[nodiscard]] int elapsed_steps() const override { return steps_; }
  void save_state(posa::io::ByteWriter& out) const override;
  void load_state(posa::io::ByteReader& in) override;

 private:
  void substep(const double tau[2]);
  void fingertip(double& x, double& y) const;
  void observe(std::span<double> obs) const;

  posa::VectorD low_, high_;
  double q_[2] = {0, 0}, dq_[2] = {0, 0}, target_[2] = {0, 0};
  int steps_ = 0;
};

// Adds TwoLinkReacher-v0 to posa's registry.
void register_reacher();

}  // namespace reacher
