// `posa demo`: a short tour of the library until the trainer lands. A
// block-covariance Gaussian policy learns a contextual quadratic bandit
// (reward -(a - W s)^T H (a - W s) / m with block-structured H) by the
// likelihood-ratio policy gradient with a batch-mean baseline, Adam and
// gradient clipping; then the policy goes through a checkpoint round trip.

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "commands.hpp"
#include "posa/io/bytes.hpp"
#include "posa/io/checkpoint.hpp"
#include "posa/nn/adam.hpp"
#include "posa/policy/gaussian_policy.hpp"

namespace posa::cli {
namespace {

struct DemoOptions {
  int act_dim = 6;
  int iterations = 300;
  int batch = 256;
  std::uint64_t seed = 1;
  double lr = 3e-3;
  std::string out = "posa-demo.posa";
};

int run_demo(const DemoOptions& opt) {
  const int m = opt.act_dim;
  const int obs_dim = m;
  Rng task_rng(opt.seed, 1000);
  // Two interacting halves: dims (0, 2, 4, ...) and (1, 3, 5, ...).
  std::vector<int> labels(static_cast<size_t>(m));
  for (int i = 0; i < m; ++i) labels[static_cast<size_t>(i)] = i % 2;
  const Partition truth = Partition::from_labels(labels);
  MatrixD h = MatrixD::Zero(m, m);
  for (const auto& block : truth.blocks()) {
    const auto d = static_cast<Index>(block.size());
    MatrixD a(d, d);
    for (Index i = 0; i < d; ++i)
      for (Index j = 0; j < d; ++j) a(i, j) = task_rng.uniform();
    const MatrixD hk = a * a.transpose() / static_cast<double>(d) + 0.1 * MatrixD::Identity(d, d);
    for (Index i = 0; i < d; ++i)
      for (Index j = 0; j < d; ++j)
        h(block[static_cast<size_t>(i)], block[static_cast<size_t>(j)]) = hk(i, j);
  }
  MatrixD w(m, obs_dim);
  for (Index i = 0; i < m; ++i)
    for (Index j = 0; j < obs_dim; ++j) w(i, j) = task_rng.normal() / std::sqrt(double(obs_dim));

  policy::GaussianPolicyConfig config;
  config.obs_dim = obs_dim;
  config.act_dim = m;
  config.covariance = policy::Covariance::kBlock;
  policy::GaussianPolicy pi(config, truth);
  Rng rng(opt.seed);
  pi.init(rng);
  nn::Adam adam(pi.num_params());
  policy::GaussianPolicy::Workspace ws;
  Matrix obs(obs_dim, opt.batch), action, xi, logp, upstream(truth.num_blocks(), opt.batch);
  Vector grad(pi.num_params());

  std::printf(
      "posa demo: block-covariance Gaussian policy on a %d-dim quadratic bandit (%d blocks)\n", m,
      truth.num_blocks());
  std::printf("%10s %16s %12s\n", "iteration", "mean reward", "entropy");
  const auto start = std::chrono::steady_clock::now();
  double reward_mean = 0.0;
  for (int it = 0; it <= opt.iterations; ++it) {
    for (Index b = 0; b < opt.batch; ++b)
      for (Index i = 0; i < obs_dim; ++i) obs(i, b) = static_cast<Scalar>(rng.normal());
    pi.sample(obs, rng, action, xi, ws);
    VectorD reward(opt.batch);
    for (Index b = 0; b < opt.batch; ++b) {
      const VectorD e = action.col(b).cast<double>() - w * obs.col(b).cast<double>();
      reward[b] = -e.dot(h * e) / m;
    }
    reward_mean = reward.mean();
    if (it % (opt.iterations / 10) == 0)
      std::printf("%10d %16.4f %12.4f\n", it, reward_mean, static_cast<double>(pi.entropy()));
    if (it == opt.iterations) break;
    // Loss = -mean(logp * (r - mean r)); every block gets the joint advantage.
    const double std_r = std::sqrt((reward.array() - reward_mean).square().mean()) + 1e-8;
    pi.log_prob_blocks(obs, action, logp, ws);
    for (Index b = 0; b < opt.batch; ++b)
      upstream.col(b).setConstant(
          static_cast<Scalar>(-(reward[b] - reward_mean) / std_r / opt.batch));
    grad.setZero();
    pi.backward(obs, ws, {.log_prob = &upstream}, grad.data());
    nn::clip_global_norm({&grad}, 0.5);
    adam.step(pi.params(), grad, opt.lr);
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::steady_clock::now() - start).count();
  // The best achievable expected reward is 0 (mean on target, covariance -> 0).
  std::printf("final mean reward %.4f after %d iterations (%.2f s)\n", reward_mean, opt.iterations,
              seconds);

  io::Checkpoint ck;
  io::ByteWriter bytes;
  pi.save(bytes);
  ck.set("policy", bytes.take());
  ck.write(opt.out);
  policy::GaussianPolicy restored(config, Partition::single_block(m));
  const io::Checkpoint loaded = io::Checkpoint::read(opt.out);
  io::ByteReader in(loaded.get("policy"), "demo checkpoint");
  restored.load(in);
  const bool same = restored.params() == pi.params() && restored.partition() == pi.partition();
  std::printf("checkpoint %s written and reloaded: %s (partition %s)\n", opt.out.c_str(),
              same ? "identical" : "DIFFERENT", restored.partition().to_string().c_str());
  return same ? 0 : 1;
}

}  // namespace

void register_demo(CLI::App& app) {
  auto opt = std::make_shared<DemoOptions>();
  CLI::App* sub =
      app.add_subcommand("demo", "Short tour: a Gaussian policy learns a quadratic bandit");
  sub->add_option("--act-dim", opt->act_dim, "Action dimensions (>= 2; two interleaved blocks)")
      ->check(CLI::Range(2, 64));
  sub->add_option("--iterations", opt->iterations, "Policy-gradient iterations")
      ->check(CLI::Range(10, 100000));
  sub->add_option("--batch", opt->batch, "Samples per iteration")->check(CLI::Range(2, 1 << 20));
  sub->add_option("--seed", opt->seed, "Random seed");
  sub->add_option("--lr", opt->lr, "Adam learning rate")->check(CLI::PositiveNumber);
  sub->add_option("--out", opt->out, "Checkpoint file to write");
  add_command(sub, [opt] { return run_demo(*opt); });
}

}  // namespace posa::cli
