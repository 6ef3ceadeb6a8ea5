// posa_partition_study: how well each split method and the partition
// learner recover planted partitions from noisy Hessian statistics.
//
// A scenario plants K blocks on m permuted dims (as the quadratic task
// draws them: sizes start at 2, the remaining dims go to random blocks) and
// produces, each iteration t, a matrix that imitates a critic's statistic
// mean |offdiag(V V^T)|:
//   H_t(i, j) = | r(t) S(i, j) + sigma Z_t(i, j) |
// S is the planted interaction (inside a block: block strength
// U(0.5, 1.5) times |N(1, 0.3^2)|; across blocks: 0), r(t) = 1 - exp(-t/5)
// models a critic that starts knowing nothing, and Z_t is standard normal
// noise re-drawn every iteration but correlated with the previous
// iteration's (AR(1), rho = 0.5), because a critic is refitted from its
// last state, not from scratch.
//
// A second set of scenarios re-draws the planted partition (and its
// strengths) at iteration T/2, to measure how long smoothing and hysteresis
// take to follow a change.
//
// Each procedure sees the same sequences. Reported per noise level sigma:
// the mean ARI against the planted partition over the second half of the
// iterations, the share of iterations whose partition differs from the
// previous one, and the iteration from which the ARI stays >= 0.9 to the
// end (runs that never settle count as iterations + 1).
//
//   posa_partition_study [--seeds N] [--iterations T] [--threads N] [--json] [--sweep]
//                        [--auto-sweep]

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <numeric>
#include <string>
#include <utility>
#include <vector>

#include "posa/core/error.hpp"
#include "posa/core/rng.hpp"
#include "posa/core/thread_pool.hpp"
#include "posa/core/types.hpp"
#include "posa/partition/learner.hpp"
#include "posa/partition/partition.hpp"
#include "posa/partition/split.hpp"

namespace {

using posa::Index;
using posa::MatrixD;
using posa::Partition;
using posa::Rng;
using posa::partition::AutoKRule;
using posa::partition::LearnerConfig;
using posa::partition::PartitionLearner;
using posa::partition::SplitMethod;

constexpr int kDims[] = {6, 12, 20, 40};
constexpr double kNoise[] = {0.2, 0.5, 1.0};
constexpr SplitMethod kMethods[] = {SplitMethod::kGreedy, SplitMethod::kAverageLinkage,
                                    SplitMethod::kSpectral, SplitMethod::kRecursiveCut};
constexpr AutoKRule kRules[] = {AutoKRule::kComponents, AutoKRule::kLinkage};
constexpr double kNoiseCorrelation = 0.5;
constexpr double kRampIterations = 5.0;
constexpr double kSettleAri = 0.9;

struct Options {
  int seeds = 8;
  int iterations = 100;
  int threads = 2;
  bool json = false;
  bool sweep = false;
  bool auto_sweep = false;
};

struct Scenario {
  int m = 0;
  int k = 0;
  double noise = 0.0;
  std::uint64_t seed = 0;
  bool change = false;  // a new planted partition from iteration T/2 + 1
};

int planted_k(int m) {
  return std::max(2, static_cast<int>(std::lround(m / 5.0)));
}

Partition plant(int m, int k, Rng& rng) {
  std::vector<int> sizes(static_cast<size_t>(k), 2);
  for (int extra = 2 * k; extra < m; ++extra) ++sizes[rng.below(static_cast<std::uint64_t>(k))];
  std::vector<int> order(static_cast<size_t>(m));
  std::iota(order.begin(), order.end(), 0);
  for (size_t i = order.size() - 1; i > 0; --i) std::swap(order[i], order[rng.below(i + 1)]);
  std::vector<std::vector<int>> blocks;
  size_t next = 0;
  for (int s : sizes) {
    blocks.emplace_back(order.begin() + static_cast<std::ptrdiff_t>(next),
                        order.begin() + static_cast<std::ptrdiff_t>(next + static_cast<size_t>(s)));
    next += static_cast<size_t>(s);
  }
  return Partition(m, std::move(blocks));
}

struct Planted {
  Partition truth;
  MatrixD signal;
};

Planted plant_signal(const Scenario& sc, Rng& rng) {
  Partition truth = plant(sc.m, sc.k, rng);
  const Index m = sc.m;
  MatrixD signal = MatrixD::Zero(m, m);
  std::vector<double> strength(static_cast<size_t>(truth.num_blocks()));
  for (double& s : strength) s = rng.uniform(0.5, 1.5);
  for (Index i = 0; i < m; ++i)
    for (Index j = i + 1; j < m; ++j)
      if (truth.same_block(static_cast<int>(i), static_cast<int>(j)))
        signal(i, j) = signal(j, i) =
            strength[static_cast<size_t>(truth.block_of(static_cast<int>(i)))] *
            std::abs(1.0 + 0.3 * rng.normal());
  return {std::move(truth), std::move(signal)};
}

struct Sequence {
  std::vector<Partition> truth;  // per iteration
  std::vector<MatrixD> h;
  int change_at = 0;  // first iteration of the second partition (0: none)
};

Sequence generate(const Scenario& sc, int iterations) {
  Rng rng(sc.seed, static_cast<std::uint64_t>(sc.m));
  const Planted first = plant_signal(sc, rng);
  // Drawn for every scenario, so that the first half of a changing
  // scenario is the same sequence as its stationary twin.
  const Planted second = plant_signal(sc, rng);
  const Index m = sc.m;
  Rng noise_rng = rng.stream(1000 + static_cast<std::uint64_t>(sc.m));
  MatrixD z = MatrixD::Zero(m, m);
  const double keep = kNoiseCorrelation;
  const double fresh = std::sqrt(1.0 - keep * keep);
  Sequence seq;
  seq.change_at = sc.change ? iterations / 2 + 1 : 0;
  for (int t = 1; t <= iterations; ++t) {
    const bool later = sc.change && t >= seq.change_at;
    const Planted& p = later ? second : first;
    const double ramp = 1.0 - std::exp(-t / kRampIterations);
    MatrixD h = MatrixD::Zero(m, m);
    for (Index i = 0; i < m; ++i)
      for (Index j = i + 1; j < m; ++j) {
        z(i, j) = t == 1 ? noise_rng.normal() : keep * z(i, j) + fresh * noise_rng.normal();
        h(i, j) = h(j, i) = std::abs(ramp * p.signal(i, j) + sc.noise * z(i, j));
      }
    seq.h.push_back(std::move(h));
    seq.truth.push_back(p.truth);
  }
  return seq;
}

struct Metrics {
  double ari = 0.0;      // mean over the second half
  double changed = 0.0;  // share of iterations with a new partition
  double settle = 0.0;   // first iteration from which ARI >= 0.9 holds
  double settled = 0.0;  // 1 if that happens at all
};

Metrics run(const Sequence& seq, const LearnerConfig& config) {
  const int iterations = static_cast<int>(seq.h.size());
  PartitionLearner learner(seq.truth.front().num_dims(), config);
  Metrics out;
  int half = 0, changes = 0;
  int settle = iterations + 1;
  Partition previous = learner.current();
  for (int t = 1; t <= iterations; ++t) {
    const Partition& p = learner.update(seq.h[static_cast<size_t>(t - 1)]);
    const double ari =
        posa::partition::adjusted_rand_index(p, seq.truth[static_cast<size_t>(t - 1)]);
    if (t > iterations / 2) {
      out.ari += ari;
      ++half;
    }
    if (t > 1 && !(p == previous)) ++changes;
    if (ari < kSettleAri || t < seq.change_at) {
      settle = iterations + 1;
    } else if (settle > iterations) {
      settle = t;
    }
    previous = p;
  }
  out.ari /= half;
  out.changed = iterations > 1 ? static_cast<double>(changes) / (iterations - 1) : 0.0;
  // After a change, count from the change.
  out.settle = settle - (seq.change_at > 0 ? seq.change_at - 1 : 0);
  out.settled = settle <= iterations ? 1.0 : 0.0;
  return out;
}

struct Procedure {
  std::string method;
  std::string k_mode;  // "fixed" or "auto <rule>"
  std::string name;    // "raw" (the paper's procedure) or "learner"
  LearnerConfig config;
  bool fixed_k = false;
};

// What the paper does: split the raw statistic of each iteration afresh.
LearnerConfig raw_config(SplitMethod method, AutoKRule rule, double tau) {
  LearnerConfig c;
  c.method = method;
  c.auto_rule = rule;
  c.tau = tau;
  c.smoothing = 0.0;
  c.warmup = 0;
  c.patience = 1;
  return c;
}

struct Totals {
  Metrics sum;
  int count = 0;
  void add(const Metrics& m) {
    sum.ari += m.ari;
    sum.changed += m.changed;
    sum.settle += m.settle;
    sum.settled += m.settled;
    ++count;
  }
  [[nodiscard]] Metrics mean() const {
    Metrics m = sum;
    const double n = std::max(count, 1);
    m.ari /= n;
    m.changed /= n;
    m.settle /= n;
    m.settled /= n;
    return m;
  }
};

std::vector<Scenario> scenarios(int seeds) {
  std::vector<Scenario> out;
  for (bool change : {false, true})
    for (int m : kDims)
      for (double noise : kNoise)
        for (int s = 0; s < seeds; ++s)
          out.push_back({m, planted_k(m), noise, static_cast<std::uint64_t>(s + 1), change});
  return out;
}

// results[p][s]: procedure p on scenario s.
std::vector<std::vector<Metrics>> evaluate(const std::vector<Procedure>& procs,
                                           const std::vector<Scenario>& scs, const Options& opt,
                                           posa::ThreadPool& pool) {
  std::vector<std::vector<Metrics>> results(procs.size(), std::vector<Metrics>(scs.size()));
  pool.run(static_cast<int>(scs.size()), [&](int s) {
    const Scenario& sc = scs[static_cast<size_t>(s)];
    const Sequence seq = generate(sc, opt.iterations);
    for (size_t p = 0; p < procs.size(); ++p) {
      LearnerConfig c = procs[p].config;
      c.subspaces = procs[p].fixed_k ? sc.k : 0;
      results[p][static_cast<size_t>(s)] = run(seq, c);
    }
  });
  return results;
}

// Mean over the scenarios that `keep` selects.
template <class Keep>
Metrics aggregate(const std::vector<Metrics>& row, const std::vector<Scenario>& scs, Keep keep) {
  Totals t;
  for (size_t s = 0; s < scs.size(); ++s)
    if (keep(scs[s])) t.add(row[s]);
  return t.mean();
}

std::string fmt(const char* f, double x) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), f, x);
  return buf;
}

// Per noise level: ARI, changed, settle; then the ARI over every noise level.
void print_table(std::FILE* f, const std::vector<Procedure>& procs,
                 const std::vector<std::vector<Metrics>>& results, const std::vector<Scenario>& scs,
                 bool change) {
  std::fprintf(f, "| method | K | procedure |");
  for (double n : kNoise) std::fprintf(f, " ARI s=%g | changed s=%g | settle s=%g |", n, n, n);
  std::fprintf(f, " ARI all |\n| --- | --- | --- |");
  for (size_t i = 0; i < std::size(kNoise); ++i) std::fprintf(f, " ---: | ---: | ---: |");
  std::fprintf(f, " ---: |\n");
  for (size_t p = 0; p < procs.size(); ++p) {
    std::fprintf(f, "| %s | %s | %s |", procs[p].method.c_str(), procs[p].k_mode.c_str(),
                 procs[p].name.c_str());
    for (double n : kNoise) {
      const Metrics m = aggregate(results[p], scs, [n, change](const Scenario& s) {
        return s.noise == n && s.change == change;
      });
      std::fprintf(f, " %.3f | %.1f%% | %.1f |", m.ari, 100.0 * m.changed, m.settle);
    }
    const Metrics all =
        aggregate(results[p], scs, [change](const Scenario& s) { return s.change == change; });
    std::fprintf(f, " %.3f |\n", all.ari);
  }
  std::fprintf(f, "\n");
}

void print_by_m_table(std::FILE* f, const std::vector<Procedure>& procs,
                      const std::vector<std::vector<Metrics>>& results,
                      const std::vector<Scenario>& scs) {
  std::fprintf(f, "| method | K | procedure |");
  for (int m : kDims) std::fprintf(f, " ARI m=%d (K=%d) |", m, planted_k(m));
  std::fprintf(f, "\n| --- | --- | --- |");
  for (size_t i = 0; i < std::size(kDims); ++i) std::fprintf(f, " ---: |");
  std::fprintf(f, "\n");
  for (size_t p = 0; p < procs.size(); ++p) {
    std::fprintf(f, "| %s | %s | %s |", procs[p].method.c_str(), procs[p].k_mode.c_str(),
                 procs[p].name.c_str());
    for (int m : kDims) {
      const Metrics r =
          aggregate(results[p], scs, [m](const Scenario& s) { return s.m == m && !s.change; });
      std::fprintf(f, " %.3f |", r.ari);
    }
    std::fprintf(f, "\n");
  }
  std::fprintf(f, "\n");
}

nlohmann::json config_json(const LearnerConfig& c) {
  return {{"method", posa::partition::split_method_name(c.method)},
          {"auto_rule", posa::partition::auto_k_rule_name(c.auto_rule)},
          {"smoothing", c.smoothing},
          {"warmup", c.warmup},
          {"patience", c.patience},
          {"tau", c.tau}};
}

nlohmann::json metrics_json(const Metrics& r) {
  return {{"ari_last_half", r.ari},
          {"changed_fraction", r.changed},
          {"settle_iteration", r.settle},
          {"settled_fraction", r.settled}};
}

nlohmann::json to_json(const std::vector<Procedure>& procs,
                       const std::vector<std::vector<Metrics>>& results,
                       const std::vector<Scenario>& scs) {
  nlohmann::json rows = nlohmann::json::array();
  for (size_t p = 0; p < procs.size(); ++p)
    for (bool change : {false, true})
      for (int m : kDims)
        for (double n : kNoise) {
          const Metrics r = aggregate(results[p], scs, [m, n, change](const Scenario& s) {
            return s.m == m && s.noise == n && s.change == change;
          });
          nlohmann::json row{{"k", procs[p].k_mode},
                             {"procedure", procs[p].name},
                             {"config", config_json(procs[p].config)},
                             {"scenario", change ? "change" : "stationary"},
                             {"m", m},
                             {"planted_k", planted_k(m)},
                             {"noise", n}};
          row.update(metrics_json(r));
          rows.push_back(std::move(row));
        }
  return rows;
}

void print_sweep(const std::vector<Procedure>& procs,
                 const std::vector<std::vector<Metrics>>& results, const std::vector<Scenario>& scs,
                 const Options& opt, nlohmann::json& out) {
  // Keep stdout pure JSON under --json.
  std::FILE* f = opt.json ? stderr : stdout;
  std::fprintf(f,
               "| K | setting | method | ARI s=0.2 | ARI s=0.5 | ARI s=1 | ARI all | changed | "
               "settle | ARI after change | settle after change |\n");
  std::fprintf(f, "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n");
  for (size_t p = 0; p < procs.size(); ++p) {
    std::fprintf(f, "| %s | %s | %s |", procs[p].k_mode.c_str(), procs[p].name.c_str(),
                 procs[p].method.c_str());
    for (double n : kNoise) {
      const Metrics m =
          aggregate(results[p], scs, [n](const Scenario& s) { return s.noise == n && !s.change; });
      std::fprintf(f, " %.3f |", m.ari);
    }
    const Metrics all = aggregate(results[p], scs, [](const Scenario& s) { return !s.change; });
    const Metrics moved = aggregate(results[p], scs, [](const Scenario& s) { return s.change; });
    std::fprintf(f, " %.3f | %.1f%% | %.1f | %.3f | %.1f |\n", all.ari, 100.0 * all.changed,
                 all.settle, moved.ari, moved.settle);
    out.push_back({{"k", procs[p].k_mode},
                   {"setting", procs[p].name},
                   {"config", config_json(procs[p].config)},
                   {"stationary", metrics_json(all)},
                   {"change", metrics_json(moved)}});
  }
  std::fprintf(f, "\n");
}

// Sweeps around the defaults, for choosing them. Each row is the mean over
// every m and noise level; mincut is left out (it loses everywhere in the
// main table and is the slowest).
void sweep(const std::vector<Scenario>& scs, const Options& opt, posa::ThreadPool& pool,
           nlohmann::json& out) {
  const LearnerConfig base;
  std::vector<Procedure> procs;
  const auto add = [&](const std::string& label, LearnerConfig c, bool fixed) {
    for (SplitMethod method :
         {SplitMethod::kGreedy, SplitMethod::kAverageLinkage, SplitMethod::kSpectral}) {
      c.method = method;
      procs.push_back(
          {posa::partition::split_method_name(method), fixed ? "fixed" : "auto", label, c, fixed});
    }
  };
  for (double a : {0.0, 0.5, 0.8, 0.9, 0.95})
    for (int p : {1, 2, 3, 5}) {
      LearnerConfig c = base;
      c.smoothing = a;
      c.patience = p;
      add("smoothing=" + fmt("%g", a) + " patience=" + std::to_string(p), c, true);
    }
  for (double a : {0.8, 0.9, 0.95})
    for (double tau : {1.5, 2.0, 2.5, 3.0})
      for (int p : {1, 3}) {
        LearnerConfig c = base;
        c.auto_rule = AutoKRule::kComponents;
        c.smoothing = a;
        c.tau = tau;
        c.patience = p;
        add("smoothing=" + fmt("%g", a) + " tau=" + fmt("%g", tau) +
                " patience=" + std::to_string(p),
            c, false);
      }
  for (bool fixed : {true, false})
    for (int w : {0, 3, 5, 10}) {
      LearnerConfig c = base;
      c.warmup = w;
      add("warmup=" + std::to_string(w), c, fixed);
    }
  for (double tau : {2.0, 3.0, 4.0, 6.0})
    add("raw tau=" + fmt("%g", tau), raw_config(SplitMethod::kGreedy, AutoKRule::kComponents, tau),
        false);
  print_sweep(procs, evaluate(procs, scs, opt, pool), scs, opt, out);
}

// Auto K only: each rule by tau and smoothing (patience 3, the other
// settings at their defaults), for greedy and average linkage.
void auto_sweep(const std::vector<Scenario>& scs, const Options& opt, posa::ThreadPool& pool,
                nlohmann::json& out) {
  const LearnerConfig base;
  std::vector<Procedure> procs;
  const auto taus = [](AutoKRule rule) {
    return rule == AutoKRule::kComponents ? std::vector<double>{1.5, 2.0, 2.5, 3.0}
                                          : std::vector<double>{1.25, 1.5, 1.75, 2.0, 2.5, 3.0};
  };
  for (AutoKRule rule : kRules)
    for (double a : {0.8, 0.9, 0.95})
      for (double tau : taus(rule))
        for (SplitMethod method : {SplitMethod::kGreedy, SplitMethod::kAverageLinkage}) {
          LearnerConfig c = base;
          c.method = method;
          c.auto_rule = rule;
          c.smoothing = a;
          c.tau = tau;
          procs.push_back({posa::partition::split_method_name(method),
                           std::string("auto ") + posa::partition::auto_k_rule_name(rule),
                           "smoothing=" + fmt("%g", a) + " tau=" + fmt("%g", tau), c, false});
        }
  print_sweep(procs, evaluate(procs, scs, opt, pool), scs, opt, out);
}

Options parse(int argc, char** argv) {
  Options opt;
  const auto value = [&](int& i) -> int {
    POSA_REQUIRE(i + 1 < argc, std::string(argv[i]) + " needs a value");
    const std::string text = argv[++i];
    char* end = nullptr;
    const long v = std::strtol(text.c_str(), &end, 10);
    POSA_REQUIRE(end && *end == '\0' && v > 0 && v < 100000,
                 std::string(argv[i - 1]) + " expects a positive integer, got '" + text + "'");
    return static_cast<int>(v);
  };
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--seeds") {
      opt.seeds = value(i);
    } else if (a == "--iterations") {
      opt.iterations = value(i);
    } else if (a == "--threads") {
      opt.threads = value(i);
    } else if (a == "--json") {
      opt.json = true;
    } else if (a == "--sweep") {
      opt.sweep = true;
    } else if (a == "--auto-sweep") {
      opt.auto_sweep = true;
    } else if (a == "--help" || a == "-h") {
      std::printf(
          "usage: posa_partition_study [--seeds N] [--iterations T] [--threads N] [--json] "
          "[--sweep] [--auto-sweep]\n");
      std::exit(0);
    } else {
      throw posa::Error("unknown option '" + a +
                        "' (known: --seeds, --iterations, --threads, --json, --sweep, "
                        "--auto-sweep)");
    }
  }
  POSA_REQUIRE(opt.iterations >= 2, "--iterations must be at least 2");
  return opt;
}

int study(const Options& opt) {
  const auto start = std::chrono::steady_clock::now();
  posa::ThreadPool pool(opt.threads);
  const auto scs = scenarios(opt.seeds);
  const LearnerConfig defaults;
  std::vector<Procedure> procs;
  const auto add = [&](SplitMethod method, AutoKRule rule, bool fixed) {
    const std::string name = posa::partition::split_method_name(method);
    const std::string k_mode =
        fixed ? "fixed" : std::string("auto ") + posa::partition::auto_k_rule_name(rule);
    const double tau = posa::partition::default_tau(rule);
    procs.push_back({name, k_mode, "raw", raw_config(method, rule, tau), fixed});
    LearnerConfig c = defaults;
    c.method = method;
    c.auto_rule = rule;
    c.tau = tau;
    procs.push_back({name, k_mode, "learner", c, fixed});
  };
  for (SplitMethod method : kMethods) add(method, defaults.auto_rule, true);
  for (AutoKRule rule : kRules)
    for (SplitMethod method : kMethods) add(method, rule, false);
  const auto results = evaluate(procs, scs, opt, pool);
  nlohmann::json sweep_rows = nlohmann::json::array();
  if (!opt.json) {
    std::printf(
        "Planted partitions: m in {6, 12, 20, 40}, K = max(2, round(m/5)), %d seeds, %d "
        "iterations, noise s in {0.2, 0.5, 1}.\n",
        opt.seeds, opt.iterations);
    std::printf(
        "learner: %s, smoothing %g, warmup %d, patience %d, auto K by %s with tau %g (each rule's "
        "rows use its default tau: components %g, linkage %g); raw: smoothing 0, warmup 0, "
        "patience 1 (greedy raw is the paper's procedure).\n",
        posa::partition::split_method_name(defaults.method), defaults.smoothing, defaults.warmup,
        defaults.patience, posa::partition::auto_k_rule_name(defaults.auto_rule), defaults.tau,
        posa::partition::default_tau(AutoKRule::kComponents),
        posa::partition::default_tau(AutoKRule::kLinkage));
    std::printf(
        "ARI: mean over the last half; changed: share of iterations with a new partition; settle: "
        "first iteration from which ARI >= %.1f holds to the end (never = %d).\n\n",
        kSettleAri, opt.iterations + 1);
    std::printf("Stationary planted partition:\n\n");
    print_table(stdout, procs, results, scs, false);
    std::printf("Stationary, ARI by m:\n\n");
    print_by_m_table(stdout, procs, results, scs);
    std::printf(
        "Partition re-drawn at iteration %d (ARI over the last half is against the new one; "
        "settle counts from the change):\n\n",
        opt.iterations / 2 + 1);
    print_table(stdout, procs, results, scs, true);
  }
  if (opt.sweep) sweep(scs, opt, pool, sweep_rows);
  if (opt.auto_sweep) auto_sweep(scs, opt, pool, sweep_rows);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (opt.json) {
    nlohmann::json doc{{"seeds", opt.seeds},
                       {"iterations", opt.iterations},
                       {"defaults", config_json(defaults)},
                       {"rows", to_json(procs, results, scs)},
                       {"sweep", sweep_rows},
                       {"seconds", seconds}};
    std::printf("%s\n", doc.dump(2).c_str());
  } else {
    std::printf("(%.1f s)\n", seconds);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return study(parse(argc, argv));
  } catch (const posa::Error& e) {
    std::fprintf(stderr, "posa_partition_study: %s\n", e.what());
    return 2;
  }
}
