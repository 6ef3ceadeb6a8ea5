// posa_rank_study: how many of a quadratic task's blocks a factorization
// machine of latent size r can show (docs/RESULTS.md, "How many blocks a
// rank-n_fm critic can show").
//
// The critic's pairwise term is diag(d) + V V^T with V of m x n_fm, and
// the partition is read off |offdiag(V V^T)|. On Quadratic-m<M>-k<K> the
// advantage's action Hessian is -2 H / M, the same at every state (and in
// policy units diag(sigma) H diag(sigma), the same blocks), so a critic
// fitted by least squares tends to the best diagonal-plus-rank-r fit of H
// (partition/factor_fit.hpp). For each rank this program reports that
// fit's off-diagonal error; the blocks it shows (a true block is shown when
// the fitted statistic keeps at least a tenth of the block's own
// off-diagonal weight); the share of the statistic that falls across the
// true blocks; and the ARI against the task's partition of the split
// training uses (average linkage) at the true K. The automatic K is left
// out: its rule compares group means with the statistic's noise floor,
// which an exact fit does not have. The fit is a local minimum, so these
// are what a least-squares critic of that rank tends to, not a bound.
//
//   posa_rank_study --env Quadratic-m200-k40 [--ranks 4,8,16,...]
//                   [--alternations N] [--descent-steps N] [--json]

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "posa/core/error.hpp"
#include "posa/core/types.hpp"
#include "posa/env/quadratic.hpp"
#include "posa/partition/factor_fit.hpp"
#include "posa/partition/partition.hpp"
#include "posa/partition/split.hpp"

namespace {

using posa::MatrixD;
using posa::Partition;
namespace part = posa::partition;

struct Options {
  std::string env = "Quadratic-m200-k40";
  std::vector<int> ranks;  // empty: 4, 8, 16, ... up to m, plus K, 2K and 3K
  part::FactorFitOptions fit{.max_alternations = 50, .max_descent_steps = 500, .tolerance = 1e-8};
  bool json = false;
};

struct Row {
  int rank = 0;
  double offdiag_error = 0, cut_fraction = 0, ari_true_k = 0, seconds = 0;
  int blocks_shown = 0, alternations = 0, descent_steps = 0;
};

int parse_int(const std::string& flag, const std::string& text) {
  char* end = nullptr;
  const long v = std::strtol(text.c_str(), &end, 10);
  POSA_REQUIRE(end != text.c_str() && *end == '\0' && v >= 0 && v <= 1000000,
               flag + " expects a non-negative integer, got '" + text + "'");
  return static_cast<int>(v);
}

Options parse(int argc, char** argv) {
  Options opt;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--json") {
      opt.json = true;
      continue;
    }
    POSA_REQUIRE(i + 1 < argc, a + " needs a value");
    const std::string v = argv[++i];
    if (a == "--env") {
      opt.env = v;
    } else if (a == "--ranks") {
      std::stringstream in(v);
      for (std::string item; std::getline(in, item, ',');) {
        const int r = parse_int("--ranks", item);
        POSA_REQUIRE(r >= 1, "--ranks: every rank must be at least 1");
        opt.ranks.push_back(r);
      }
    } else if (a == "--alternations") {
      opt.fit.max_alternations = parse_int(a, v);
    } else if (a == "--descent-steps") {
      opt.fit.max_descent_steps = parse_int(a, v);
    } else {
      throw posa::Error("unknown option '" + a +
                        "' (--env, --ranks, --alternations, --descent-steps, --json)");
    }
  }
  return opt;
}

std::vector<int> default_ranks(int m, int k) {
  std::vector<int> ranks;
  for (int r = 4; r < m; r *= 2) ranks.push_back(r);
  for (int r : {k, 2 * k, 3 * k, m})
    if (r <= m) ranks.push_back(r);
  std::sort(ranks.begin(), ranks.end());
  ranks.erase(std::unique(ranks.begin(), ranks.end()), ranks.end());
  return ranks;
}

// |offdiag(M)| as the partition learner sees it.
MatrixD statistic(const MatrixD& m) {
  MatrixD s = m.cwiseAbs();
  s.diagonal().setZero();
  return s;
}

// Within-block weight of s over that of the exact statistic, per true block.
int blocks_shown(const MatrixD& s, const MatrixD& exact, const Partition& truth) {
  int shown = 0;
  for (const auto& block : truth.blocks()) {
    double kept = 0, full = 0;
    for (int i : block)
      for (int j : block) {
        kept += s(i, j);
        full += exact(i, j);
      }
    if (full > 0 && kept >= 0.1 * full) ++shown;
  }
  return shown;
}

Row describe(const MatrixD& s, const MatrixD& exact, const Partition& truth) {
  Row row;
  row.blocks_shown = blocks_shown(s, exact, truth);
  row.cut_fraction = part::cut_fraction(s, truth);
  row.ari_true_k = part::adjusted_rand_index(
      part::split(s, truth.num_blocks(), part::SplitMethod::kAverageLinkage), truth);
  return row;
}

Row measure(const MatrixD& h, const Partition& truth, int rank, const Options& opt) {
  const auto t0 = std::chrono::steady_clock::now();
  const auto fit = part::fit_factor_model(h, rank, opt.fit);
  Row row = describe(statistic(fit.factor * fit.factor.transpose()), statistic(h), truth);
  row.rank = rank;
  row.offdiag_error = fit.offdiag_error;
  row.alternations = fit.alternations;
  row.descent_steps = fit.descent_steps;
  row.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return row;
}

int study(const Options& opt) {
  const posa::env::QuadraticTask task(posa::env::parse_quadratic(opt.env, {}));
  const MatrixD& h = task.hessian();
  const Partition& truth = task.partition();
  const int m = task.m();
  std::vector<int> ranks = opt.ranks.empty() ? default_ranks(m, truth.num_blocks()) : opt.ranks;
  for (int r : ranks)
    POSA_REQUIRE(r <= m,
                 "--ranks: rank " + std::to_string(r) + " exceeds m = " + std::to_string(m));

  // The exact statistic first: what a critic of unlimited rank shows.
  const Row exact = describe(statistic(h), statistic(h), truth);

  std::vector<Row> rows;
  if (!opt.json)
    std::printf(
        "%s: m = %d, K = %d\n| rank | off-diagonal error | blocks shown | cut fraction | "
        "ARI (true K) | alternations | descent steps | s |\n| ---: | ---: | ---: | ---: | "
        "---: | ---: | ---: | ---: |\n",
        opt.env.c_str(), m, truth.num_blocks());
  const auto print = [&](const Row& r) {
    if (opt.json) return;
    const std::string rank = r.rank == 0 ? std::string("H itself") : std::to_string(r.rank);
    std::printf("| %s | %.3f | %d | %.4f | %.3f | %d | %d | %.1f |\n", rank.c_str(),
                r.offdiag_error, r.blocks_shown, r.cut_fraction, r.ari_true_k, r.alternations,
                r.descent_steps, r.seconds);
    std::fflush(stdout);
  };
  print(exact);
  for (int r : ranks) {
    rows.push_back(measure(h, truth, r, opt));
    print(rows.back());
  }
  if (opt.json) {
    nlohmann::json out = {{"env", opt.env}, {"m", m}, {"k", truth.num_blocks()}};
    rows.insert(rows.begin(), exact);
    for (const Row& r : rows)
      out["rows"].push_back({{"rank", r.rank},
                             {"offdiag_error", r.offdiag_error},
                             {"blocks_shown", r.blocks_shown},
                             {"cut_fraction", r.cut_fraction},
                             {"ari_true_k", r.ari_true_k},
                             {"alternations", r.alternations},
                             {"descent_steps", r.descent_steps},
                             {"seconds", r.seconds}});
    std::printf("%s\n", out.dump(2).c_str());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return study(parse(argc, argv));
  } catch (const posa::Error& e) {
    std::fprintf(stderr, "posa_rank_study: %s\n", e.what());
    return 2;
  }
}
