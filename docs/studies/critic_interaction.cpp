// Study behind two critic defaults (docs/RESULTS.md, "Partition learning in
// training"): fits the wide & deep critic to the normalised reward of a
// quadratic task under a unit-variance policy and prints, per epoch, the
// in-block / cross-block ratio of the interaction statistic in both forms
// (mean of |V V^T| and |mean of V V^T|). Not part of the build; compile
// against a release build of the library (same -march as the library):
//   g++ -std=c++20 -O2 -march=native -Iinclude -Ibuild/generated -I/usr/include/eigen3 \
//     docs/studies/critic_interaction.cpp build/src/libposa.a -lmujoco -lpthread -o
//     critic_interaction
//   ./critic_interaction EPOCHS TASK V_BIAS_SCALE BETA2 BETA1 N_FM
// e.g. ./critic_interaction 30 Quadratic-m40-k8 0 1 -1 8
#include <cstdio>

#include "posa/critic/wide_deep.hpp"
#include "posa/env/quadratic.hpp"
#include "posa/env/registry.hpp"
using namespace posa;
int main(int argc, char** argv) {
  const int epochs = argc > 1 ? atoi(argv[1]) : 30;
  env::QuadraticTask task(env::parse_quadratic(argc > 2 ? argv[2] : "Quadratic-m40-k8", {}));
  const Index m = task.m(), n = 16384;
  Rng rng(1, 2);
  MatrixD s(m, n), a(m, n);
  for (Index j = 0; j < n; ++j)
    for (Index i = 0; i < m; ++i) {
      s(i, j) = rng.normal();
      a(i, j) = rng.normal();
    }
  Vector t(n);
  for (Index j = 0; j < n; ++j) t(j) = task.reward(s.col(j), a.col(j));
  t.array() -= t.mean();
  t /= std::sqrt(t.squaredNorm() / n);
  critic::WideDeepConfig cc;
  cc.obs_dim = m;
  cc.act_dim = m;
  cc.n_fm = argc > 6 ? atoi(argv[6]) : 4;
  critic::WideDeepCritic c(cc);
  Vector p(c.num_params());
  c.init(p.data(), rng);
  const double vscale = argc > 3 ? atof(argv[3]) : 0.0, beta2 = argc > 4 ? atof(argv[4]) : 1.0;
  {
    auto& sn = c.state_network();
    const Index L = sn.num_layers() - 1;
    auto b = sn.bias(p.data(), L);
    for (Index r = 1 + 2 * m; r < b.size(); ++r) b(r) = vscale * rng.normal();
    p(p.size() - 1) = beta2;
    p(p.size() - 2) = argc > 5 ? atof(argv[5]) : 1.0;
  }
  nn::Adam adam(c.num_params(), {.epsilon = 1e-5, .weight_decay = 1e-4});
  critic::CriticFitter f(c, {.epochs = 1, .minibatches = 64, .learning_rate = 1e-3});
  Matrix sf = s.cast<float>(), af = a.cast<float>();
  for (int e = 0; e < epochs; ++e) {
    double l = f.fit(p, adam, sf, af, t, rng);
    critic::WideDeepCritic::Cache cache;
    c.forward(p.data(), sf.leftCols(1024), af.leftCols(1024), cache);
    MatrixD h = MatrixD::Zero(m, m);
    c.accumulate_abs_interaction(cache, h);
    Matrix acc = Matrix::Zero(m, m), one;
    for (Index b = 0; b < 1024; ++b) {
      c.interaction(p.data(), cache, b, one);
      acc += one;
    }
    double in2 = 0, out2 = 0;
    for (int i = 0; i < m; ++i)
      for (int j = 0; j < m; ++j)
        if (i != j) {
          if (task.partition().same_block(i, j))
            in2 += std::abs(acc(i, j));
          else
            out2 += std::abs(acc(i, j));
        }
    double in = 0, out = 0;
    int ni = 0, no = 0;
    for (int i = 0; i < m; ++i)
      for (int j = 0; j < m; ++j)
        if (i != j) {
          if (task.partition().same_block(i, j)) {
            in += h(i, j);
            ++ni;
          } else {
            out += h(i, j);
            ++no;
          }
        }
    if (e % 5 == 4 || e == 0)
      std::printf(
          "epoch %d mse %.4f in %.4g out %.4g mean-of-abs ratio %.2f abs-of-mean ratio %.2f beta "
          "%.3f %.3f\n",
          e, l, in / ni / 1024, out / no / 1024, (in / ni) / (out / no), (in2 / ni) / (out2 / no),
          p(p.size() - 2), p(p.size() - 1));
  }
}
