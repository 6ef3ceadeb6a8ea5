#include "bench_update.hpp"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <thread>

#include "bench_timing.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/core/error.hpp"
#include "posa/core/rng.hpp"

namespace posa::cli {
namespace {

using Clock = BenchClock;

// Products of n x n float matrices on one thread, C += A B, for about
// `seconds`: FLOP/s (2 n^3 per product).
double gemm_rate(Index n, double seconds) {
  Rng rng(5);
  Matrix a(n, n), b(n, n), c = Matrix::Zero(n, n);
  for (Index j = 0; j < n; ++j)
    for (Index i = 0; i < n; ++i) {
      a(i, j) = static_cast<Scalar>(rng.normal());
      b(i, j) = static_cast<Scalar>(rng.normal());
    }
  c.noalias() += a * b;  // warm-up: packing buffers, caches, clock
  long products = 0;
  const auto start = Clock::now();
  do {
    c.noalias() += a * b;
    ++products;
  } while (elapsed(start) < seconds);
  const double rate = 2.0 * static_cast<double>(n * n * n) * products / elapsed(start);
  volatile Scalar sink = c(0, 0);  // keeps the products
  (void)sink;
  return rate;
}

// The peak: the median of 5 windows, each thread running its own products.
double gemm_peak(int threads) {
  constexpr Index kN = 512;
  std::vector<double> windows;
  for (int w = 0; w < 5; ++w) {
    std::vector<double> rates(static_cast<size_t>(threads));
    std::vector<std::thread> pool;
    for (int t = 1; t < threads; ++t)
      pool.emplace_back([&rates, t] { rates[static_cast<size_t>(t)] = gemm_rate(kN, 0.2); });
    rates[0] = gemm_rate(kN, 0.2);
    for (auto& t : pool) t.join();
    double sum = 0;
    for (double r : rates) sum += r;
    windows.push_back(sum);
  }
  return median(windows);
}

struct UpdateFigure {
  Index width = 0;
  int minibatch = 0, threads = 0;
  double update_gflops = 0, policy_gflops = 0, value_gflops = 0, update_ms = 0;
  double policy_flops = 0, value_flops = 0;  // per sample
};

UpdateFigure measure_update(const UpdateBenchOptions& opt, Index width, int minibatch,
                            int threads) {
  constexpr int kBatch = 4096;
  algo::RunSpec c;
  c.env = opt.env;
  c.threads = threads;
  c.envs = 16;
  c.steps_per_iteration = kBatch;
  c.epochs = 2;
  c.minibatches = kBatch / minibatch;
  c.policy_hidden = {width, width};
  c.value_hidden = {width, width};
  c.steps = static_cast<long>(kBatch) * (opt.iterations + 1);
  algo::Trainer trainer(c);
  trainer.iterate();  // warm-up
  std::vector<double> wall, policy, value;
  for (int i = 0; i < opt.iterations; ++i) {
    const algo::PhaseTimes t = trainer.iterate().times;
    wall.push_back(t.update);
    policy.push_back(t.policy_update);
    value.push_back(t.value_update);
  }
  const Index obs = trainer.policy().obs_dim(), act = trainer.policy().act_dim();
  const double samples = static_cast<double>(c.epochs) * kBatch;
  UpdateFigure f{width, minibatch, threads};
  f.policy_flops = network_flops_per_sample({obs, width, width, act});
  f.value_flops = network_flops_per_sample({obs, width, width, 1});
  const double fp = samples * f.policy_flops, fv = samples * f.value_flops;
  f.update_ms = 1e3 * median(wall) / c.epochs;
  f.update_gflops = 1e-9 * (fp + fv) / median(wall);
  f.policy_gflops = 1e-9 * fp / median(policy);
  f.value_gflops = 1e-9 * fv / median(value);
  return f;
}

}  // namespace

double network_flops_per_sample(const std::vector<Index>& sizes) {
  double flops = 0;
  for (size_t l = 0; l + 1 < sizes.size(); ++l) {
    const auto mac = static_cast<double>(sizes[l] * sizes[l + 1]);
    flops += 2 * mac + 2 * mac + (l > 0 ? 2 * mac : 0.0);
  }
  return flops;
}

int run_update_bench(const UpdateBenchOptions& opt) {
  for (int mb : opt.minibatches)
    POSA_REQUIRE(4096 % mb == 0, "bench --update: minibatch " + std::to_string(mb) +
                                     " does not divide the 4096 steps of an iteration");
  std::vector<double> peaks;
  for (int t : opt.threads) peaks.push_back(1e-9 * gemm_peak(t));
  const auto peak_of = [&](int threads) {
    for (size_t i = 0; i < opt.threads.size(); ++i)
      if (opt.threads[i] == threads) return peaks[i];
    return 0.0;
  };
  nlohmann::json rows = nlohmann::json::array();
  if (!opt.json) {
    for (size_t i = 0; i < opt.threads.size(); ++i)
      std::printf("GEMM peak (512 x 512 float products), %d thread%s: %.1f GFLOP/s\n",
                  opt.threads[i], opt.threads[i] == 1 ? "" : "s", peaks[i]);
    std::printf("\n%6s %9s %7s %11s %10s %8s %13s %12s\n", "width", "minibatch", "threads",
                "ms/epoch", "GFLOP/s", "of peak", "policy/thread", "value/thread");
  }
  for (Index w : opt.widths)
    for (int mb : opt.minibatches)
      for (int t : opt.threads) {
        const UpdateFigure f = measure_update(opt, w, mb, t);
        const double peak = peak_of(t);
        rows.push_back(
            {{"width", w},
             {"minibatch", mb},
             {"threads", t},
             {"flops_per_sample", {{"policy", f.policy_flops}, {"value", f.value_flops}}},
             {"update_ms_per_epoch", f.update_ms},
             {"update_gflops", f.update_gflops},
             {"update_share_of_peak", f.update_gflops / peak},
             {"policy_gflops_per_thread", f.policy_gflops},
             {"value_gflops_per_thread", f.value_gflops}});
        if (!opt.json) {
          std::printf("%6ld %9d %7d %11.1f %10.1f %7.1f%% %13.1f %12.1f\n", static_cast<long>(w),
                      mb, t, f.update_ms, f.update_gflops, 100 * f.update_gflops / peak,
                      f.policy_gflops, f.value_gflops);
          std::fflush(stdout);
        }
      }
  if (opt.json) {
    nlohmann::json peak_rows = nlohmann::json::object();
    for (size_t i = 0; i < opt.threads.size(); ++i)
      peak_rows[std::to_string(opt.threads[i])] = peaks[i];
    std::printf("%s\n",
                nlohmann::json{{"env", opt.env}, {"gemm_peak_gflops", peak_rows}, {"update", rows}}
                    .dump(2)
                    .c_str());
  } else {
    std::printf(
        "\n%s, two hidden layers of the width in both networks (tanh), 4096 steps per iteration "
        "on 16 environments, 2 epochs; medians over %d iterations. GFLOP/s: forward and "
        "backward FLOPs of the policy's mean and the value network over the update's wall-clock "
        "time; policy/thread and value/thread: each phase's FLOPs over its thread time (compare "
        "with the 1-thread peak)\n",
        opt.env.c_str(), opt.iterations);
  }
  return 0;
}

}  // namespace posa::cli
