// Study behind the 2x-Hopper partition finding (docs/RESULTS.md, "Partition
// learning in training"): how much block structure does the true action
// Hessian of Q have on a composite MuJoCo task, and how strong is it beside
// the advantage's own spread? No critic is involved: Q(s, a) is measured
// by the simulator.
//
// For states visited by a trained run's policy, Q(s, a) is the discounted
// return of H steps that starts with action a and then follows the policy
// (sampled actions, with the same noise for every a: common random numbers,
// so that differences in a are not buried in sampling noise), ending where
// the task terminates. The mixed second difference
//   D_ij = [Q(a+h_i e_i+h_j e_j) - Q(a+h_i e_i-h_j e_j) - Q(a-h_i e_i+h_j e_j)
//           + Q(a-h_i e_i-h_j e_j)] / (4 h_i h_j),   h_i = c * sigma_i,
// at the policy's mean action is averaged over draws of the noise and
// over states, and printed in the policy's standard-deviation units
// (D_ij sigma_i sigma_j: the size of the interaction term an action drawn
// from the policy meets). Beside it, the standard deviation of Q(s, a) over
// a ~ pi with the same noise (the spread of the advantage that the
// critic's fit sees), so that the ratio says how much of an advantage an
// interaction explains.
//
// Not part of the build; compile against a release build of the library,
// as one command line (the mpicxx part only where the library was built
// with MPI):
//   g++ -std=c++20 -O2 -march=native -Iinclude -Ibuild/generated -I/usr/include/eigen3
//     docs/studies/action_hessian.cpp build/src/libposa.a -lmujoco -lpthread
//     $(mpicxx --showme:link) -o action_hessian
//   ./action_hessian RUN_DIR [STATES=24] [HORIZON=100] [DRAWS=4] [C=0.5] [SEED=1]
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "posa/algo/saved_policy.hpp"
#include "posa/env/registry.hpp"
#include "posa/io/bytes.hpp"
#include "posa/io/checkpoint.hpp"

using namespace posa;

namespace {

std::span<double> sp(VectorD& v) {
  return {v.data(), static_cast<size_t>(v.size())};
}
std::span<const double> sp(const VectorD& v) {
  return {v.data(), static_cast<size_t>(v.size())};
}

struct Rollout {
  env::Env& env;
  const policy::GaussianPolicy& pi;
  env::ObsNormalizer norm;
  double gamma;
  int horizon;
  policy::GaussianPolicy::Workspace ws;
  MatrixD raw;
  Matrix obs, act, xi;
  VectorD a_step;

  Rollout(env::Env& e, const policy::GaussianPolicy& p, env::ObsNormalizer n, double g, int h)
      : env(e), pi(p), norm(std::move(n)), gamma(g), horizon(h) {
    raw.resize(e.obs_dim(), 1);
    a_step.resize(e.act_dim());
  }

  // Discounted return from the saved state: first action `first`, then the
  // policy with noise from `noise_seed`.
  double q(const std::vector<std::uint8_t>& state, const VectorD& first, std::uint64_t noise_seed) {
    io::ByteReader r(state, "state");
    env.load_state(r);
    Rng rng(noise_seed, 77);
    double ret = 0.0, discount = 1.0;
    VectorD o(env.obs_dim());
    a_step = first;
    for (int t = 0; t < horizon; ++t) {
      const env::StepResult s = env.step(sp(a_step), sp(o));
      ret += discount * s.reward;
      discount *= gamma;
      if (s.terminated || s.truncated) break;
      raw.col(0) = o;
      norm.normalize(raw, obs, false);
      pi.sample(obs, rng, act, xi, ws);
      a_step = act.col(0).cast<double>();
    }
    return ret;
  }
};

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: action_hessian RUN_DIR [STATES] [HORIZON] [DRAWS] [C] [SEED]\n");
    return 2;
  }
  const std::string run = argv[1];
  const int states = argc > 2 ? std::atoi(argv[2]) : 24;
  const int horizon = argc > 3 ? std::atoi(argv[3]) : 100;
  const int draws = argc > 4 ? std::atoi(argv[4]) : 4;
  const double c = argc > 5 ? std::atof(argv[5]) : 0.5;
  const std::uint64_t seed = argc > 6 ? std::strtoull(argv[6], nullptr, 10) : 1;

  const algo::SavedPolicy trained = algo::read_policy(std::filesystem::path(run));
  const algo::RunSpec& cfg = trained.spec;
  env::EnvArgs args;
  for (const auto& a : cfg.env_arg) env::parse_env_arg(a, args);
  auto env = env::make_env(cfg.env, args);
  const policy::GaussianPolicy& pi = trained.policy;
  const Index m = pi.act_dim();
  const Matrix factor = pi.factor();
  VectorD sigma(m);
  for (Index i = 0; i < m; ++i) sigma[i] = static_cast<double>(factor.row(i).norm());
  const auto truth = env->true_partition();

  Rollout roll(*env, pi, trained.obs_norm, *cfg.gamma, horizon);
  // States: every 25th step of the policy's own episodes.
  std::vector<std::vector<std::uint8_t>> saved;
  std::vector<VectorD> means;
  {
    Rng rng(seed, 5);
    VectorD o(env->obs_dim());
    env->reset(seed, sp(o));
    policy::GaussianPolicy::Workspace ws;
    Matrix obs, act, xi;
    MatrixD raw(env->obs_dim(), 1);
    env::ObsNormalizer norm = trainer->obs_normalizer();
    for (long t = 0; static_cast<int>(saved.size()) < states; ++t) {
      raw.col(0) = o;
      norm.normalize(raw, obs, false);
      if (t % 25 == 24) {
        io::ByteWriter w;
        env->save_state(w);
        saved.push_back(w.take());
        means.push_back(pi.mean(obs, ws).col(0).cast<double>());
      }
      pi.sample(obs, rng, act, xi, ws);
      const VectorD a = act.col(0).cast<double>();
      const env::StepResult s = env->step(sp(a), sp(o));
      if (s.terminated || s.truncated) env->reset(seed + static_cast<std::uint64_t>(t), sp(o));
    }
  }

  // Per (state, draw): the scaled mixed differences and the spread of Q
  // over the policy's actions.
  MatrixD sum = MatrixD::Zero(m, m), sum_sq = MatrixD::Zero(m, m);
  double spread_sum = 0.0;
  long samples = 0;
  Rng action_rng(seed, 9);
  for (size_t s = 0; s < saved.size(); ++s) {
    for (int d = 0; d < draws; ++d) {
      const std::uint64_t noise = seed * 1000003 + s * 101 + static_cast<std::uint64_t>(d);
      MatrixD dq = MatrixD::Zero(m, m);
      for (Index i = 0; i < m; ++i)
        for (Index j = i + 1; j < m; ++j) {
          double v = 0.0;
          for (int si : {1, -1})
            for (int sj : {1, -1}) {
              VectorD a = means[s];
              a[i] += si * c * sigma[i];
              a[j] += sj * c * sigma[j];
              v += si * sj * roll.q(saved[s], a, noise);
            }
          // In std units: D_ij sigma_i sigma_j = v / (4 c^2).
          dq(i, j) = dq(j, i) = v / (4 * c * c);
        }
      sum += dq;
      sum_sq += dq.cwiseProduct(dq);
      // Spread of Q over a ~ pi (same noise afterwards).
      double q_sum = 0.0, q_sq = 0.0;
      const int n_a = 16;
      for (int k = 0; k < n_a; ++k) {
        VectorD a = means[s];
        VectorD z(m);
        for (Index i = 0; i < m; ++i) z[i] = action_rng.normal();
        a += factor.cast<double>() * z;
        const double q = roll.q(saved[s], a, noise);
        q_sum += q;
        q_sq += q * q;
      }
      const double mean = q_sum / n_a;
      spread_sum += std::sqrt(std::max(0.0, q_sq / n_a - mean * mean) * n_a / (n_a - 1));
      ++samples;
    }
  }
  const double n = static_cast<double>(samples);
  const MatrixD mean = sum / n;
  const MatrixD se = ((sum_sq / n - mean.cwiseProduct(mean)).cwiseMax(0.0) / (n - 1)).cwiseSqrt();
  std::printf("%s: %zu states x %d draws, horizon %d, gamma %.3g, h = %.2g sigma\n",
              cfg.env.c_str(), saved.size(), draws, horizon, *cfg.gamma, c);
  std::printf("policy std:");
  for (Index i = 0; i < m; ++i) std::printf(" %.3f", sigma[i]);
  std::printf("\nmean spread of Q over a ~ pi (common noise): %.4g\n", spread_sum / n);
  std::printf("mean D_ij sigma_i sigma_j (standard error), upper triangle:\n");
  for (Index i = 0; i < m; ++i) {
    for (Index j = 0; j < m; ++j) {
      if (j <= i) {
        std::printf("%18s", "");
      } else {
        std::printf("  %7.3f (%6.3f)", mean(i, j), se(i, j));
      }
    }
    std::printf("\n");
  }
  if (truth) {
    double in = 0, cross = 0, in_abs = 0, cross_abs = 0;
    int n_in = 0, n_cross = 0;
    for (Index i = 0; i < m; ++i)
      for (Index j = i + 1; j < m; ++j) {
        const bool same =
            truth->block_of(static_cast<int>(i)) == truth->block_of(static_cast<int>(j));
        (same ? in : cross) += std::abs(mean(i, j));
        (same ? in_abs : cross_abs) += std::abs(mean(i, j)) / se(i, j);
        (same ? n_in : n_cross) += 1;
      }
    std::printf(
        "true blocks %s: mean |D sigma sigma| in-block %.4g, cross-block %.4g; mean |t| "
        "in-block %.2f, cross-block %.2f\n",
        truth->to_string().c_str(), in / n_in, cross / n_cross, in_abs / n_in, cross_abs / n_cross);
  }
  return 0;
}
