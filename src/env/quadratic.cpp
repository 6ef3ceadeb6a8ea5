#include "posa/env/quadratic.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <map>
#include <mutex>
#include <numeric>
#include <string>
#include <system_error>
#include <tuple>
#include <utility>
#include <vector>

#include "option_text.hpp"
#include "posa/core/error.hpp"
#include "posa/io/bytes.hpp"

namespace posa::env {
namespace {

constexpr const char* kQuadraticOptions = "seed, coupling, state, horizon, bound";
// Largest M accepted: H is dense (M x M), so a typo such as m1000000 is
// refused instead of allocating terabytes.
constexpr int kMaxDims = 4096;

// Every random quantity of the task has its own stream of the task seed, so
// that e.g. changing the coupling leaves the blocks, H_k and W unchanged.
constexpr std::uint64_t kStreamBase = 0x5175616472617469ULL;  // "Quadrati"
constexpr std::uint64_t kSizesStream = kStreamBase + 0;
constexpr std::uint64_t kPermutationStream = kStreamBase + 1;
constexpr std::uint64_t kBlocksStream = kStreamBase + 2;
constexpr std::uint64_t kCouplingStream = kStreamBase + 3;
constexpr std::uint64_t kTargetStream = kStreamBase + 4;

std::string base_id(int m, int k) {
  return "Quadratic-m" + std::to_string(m) + "-k" + std::to_string(k);
}

using detail::format_double;
using detail::parse_number;

// Reads the decimal number that starts at text[pos] into `out`, advancing
// pos. False if there is no digit; an Error if it does not fit an int.
bool read_int(const std::string& text, size_t& pos, const char* what, int& out) {
  size_t end = pos;
  while (end < text.size() && text[end] >= '0' && text[end] <= '9') ++end;
  if (end == pos) return false;
  const auto result = std::from_chars(text.data() + pos, text.data() + end, out);
  POSA_REQUIRE(result.ec == std::errc(), text + ": " + what + " is too large");
  pos = end;
  return true;
}

void check_spec(const QuadraticSpec& spec) {
  const std::string id = base_id(spec.m, spec.k);
  POSA_REQUIRE(spec.k >= 1, id + ": K must be at least 1 (K=" + std::to_string(spec.k) + ")");
  POSA_REQUIRE(spec.m >= 2 * spec.k, id + ": M must be at least 2K (M=" + std::to_string(spec.m) +
                                         ", K=" + std::to_string(spec.k) + ")");
  POSA_REQUIRE(spec.m <= kMaxDims, id + ": M must be at most " + std::to_string(kMaxDims) +
                                       " (M=" + std::to_string(spec.m) + ")");
  POSA_REQUIRE(
      std::isfinite(spec.coupling) && spec.coupling >= 0.0,
      id + ": coupling must be a finite number >= 0 (got " + format_double(spec.coupling) + ")");
  POSA_REQUIRE(spec.horizon > 0, id + ": horizon must be a positive integer (got " +
                                     std::to_string(spec.horizon) + ")");
  POSA_REQUIRE(std::isfinite(spec.bound) && spec.bound > 0.0,
               id + ": bound must be a finite number > 0 (got " + format_double(spec.bound) + ")");
}

void apply_option(const std::string& id, const std::string& key, const std::string& value,
                  QuadraticSpec& spec) {
  const auto bad = [&](const std::string& what) {
    return Error(id + ": option " + key + "='" + value + "' is invalid: " + what);
  };
  if (key == "seed") {
    if (!parse_number(value, spec.task_seed)) throw bad("expected a non-negative integer");
  } else if (key == "coupling") {
    if (!parse_number(value, spec.coupling) || !std::isfinite(spec.coupling) || spec.coupling < 0.0)
      throw bad("expected a finite number >= 0");
  } else if (key == "state") {
    if (value == "normal") {
      spec.zero_state = false;
    } else if (value == "zero") {
      spec.zero_state = true;
    } else {
      throw bad("expected normal or zero");
    }
  } else if (key == "horizon") {
    if (!parse_number(value, spec.horizon) || spec.horizon <= 0)
      throw bad("expected a positive integer");
  } else if (key == "bound") {
    if (!parse_number(value, spec.bound) || !std::isfinite(spec.bound) || spec.bound <= 0.0)
      throw bad("expected a finite number > 0");
  } else {
    throw Error(id + ": unknown option '" + key + "' (known: " + kQuadraticOptions + ")");
  }
}

bool is_contiguous(const Partition& p) {
  for (const auto& block : p.blocks())
    for (size_t i = 1; i < block.size(); ++i)
      if (block[i] != block[i - 1] + 1) return false;
  return true;
}

// The blocks: sizes start at 2 and the remaining M - 2K dims go one at a
// time to uniformly random blocks; the dims are then a random permutation,
// drawn again while every block is a contiguous run (K >= 2), so that the
// partition never coincides with the dims' order. The zero-state variant
// keeps the contiguous blocks.
Partition draw_partition(const QuadraticSpec& spec) {
  check_spec(spec);
  const auto m = static_cast<size_t>(spec.m);
  const auto k = static_cast<size_t>(spec.k);
  std::vector<size_t> sizes(k, 2);
  Rng sizes_rng(spec.task_seed, kSizesStream);
  for (size_t extra = 2 * k; extra < m; ++extra) ++sizes[sizes_rng.below(k)];

  std::vector<int> order(m);
  std::iota(order.begin(), order.end(), 0);
  Rng perm_rng(spec.task_seed, kPermutationStream);
  // A contiguous draw has probability at most 1/3 (M = 4, K = 2); the cap
  // only guards against an endless loop.
  for (int attempt = 0; attempt < 1000; ++attempt) {
    if (!spec.zero_state) shuffle(order, perm_rng);
    std::vector<std::vector<int>> blocks(k);
    size_t next = 0;
    for (size_t b = 0; b < k; ++b) {
      blocks[b].assign(order.begin() + static_cast<std::ptrdiff_t>(next),
                       order.begin() + static_cast<std::ptrdiff_t>(next + sizes[b]));
      next += sizes[b];
    }
    Partition partition(spec.m, std::move(blocks));
    if (spec.zero_state || k == 1 || !is_contiguous(partition)) return partition;
  }
  throw Error(base_id(spec.m, spec.k) + ": could not draw a non-contiguous partition");
}

}  // namespace

const char* quadratic_options_help() {
  return "seed=<uint> task seed fixing H, W and the blocks (default 0); coupling=<eps >= 0> "
         "cross-block coupling of H (default 0); state=normal|zero (zero: the paper's variant "
         "with s = 0, a* = 0, H_k = 100 A A^T, contiguous blocks; default normal); "
         "horizon=<steps > 0> (default 200); bound=<b > 0> actions clipped to [-b, b] (default 5)";
}

QuadraticSpec parse_quadratic(const std::string& id, const EnvArgs& args) {
  const size_t colon = id.find(':');
  const std::string base = id.substr(0, colon);
  const std::string form =
      "'" + base + "' is not of the form Quadratic-m<M>-k<K> (e.g. Quadratic-m10-k2)";
  const std::string prefix = "Quadratic-m";
  POSA_REQUIRE(base.compare(0, prefix.size(), prefix) == 0, form);
  size_t pos = prefix.size();
  QuadraticSpec spec;
  POSA_REQUIRE(read_int(base, pos, "M", spec.m), form);
  POSA_REQUIRE(base.compare(pos, 2, "-k") == 0, form);
  pos += 2;
  POSA_REQUIRE(read_int(base, pos, "K", spec.k), form);
  POSA_REQUIRE(pos == base.size(), form);

  const std::string name = base_id(spec.m, spec.k);
  POSA_REQUIRE(spec.k >= 1, name + ": K must be at least 1 (K=" + std::to_string(spec.k) + ")");
  POSA_REQUIRE(spec.m >= 2 * spec.k, name + ": M must be at least 2K (M=" + std::to_string(spec.m) +
                                         ", K=" + std::to_string(spec.k) + ")");

  EnvArgs options;
  if (colon != std::string::npos) {
    const std::string text = id.substr(colon + 1);
    size_t start = 0;
    while (start <= text.size()) {
      size_t end = text.find(',', start);
      if (end == std::string::npos) end = text.size();
      const std::string item = text.substr(start, end - start);
      const size_t eq = item.find('=');
      POSA_REQUIRE(eq != std::string::npos,
                   name + ": option '" + item + "' in '" + id + "' is not of the form key=value");
      options[item.substr(0, eq)] = item.substr(eq + 1);
      start = end + 1;
    }
  }
  for (const auto& [key, value] : args) options[key] = value;
  for (const auto& [key, value] : options) apply_option(name, key, value, spec);
  check_spec(spec);
  return spec;
}

QuadraticTask::QuadraticTask(const QuadraticSpec& spec)
    : spec_(spec), partition_(draw_partition(spec)) {
  const Index m = spec_.m;
  h_ = MatrixD::Zero(m, m);
  Rng blocks_rng(spec_.task_seed, kBlocksStream);
  for (const auto& dims : partition_.blocks()) {
    const auto d = static_cast<Index>(dims.size());
    MatrixD a(d, d);
    for (Index j = 0; j < d; ++j)
      for (Index i = 0; i < d; ++i) a(i, j) = blocks_rng.uniform();
    MatrixD hk = a * a.transpose();
    // The product need not round symmetrically: mirror the lower triangle.
    for (Index j = 1; j < d; ++j)
      for (Index i = 0; i < j; ++i) hk(i, j) = hk(j, i);
    if (spec_.zero_state) {
      hk *= 100.0;
    } else {
      hk /= static_cast<double>(d);
      hk.diagonal().array() += 0.1;
    }
    for (Index j = 0; j < d; ++j)
      for (Index i = 0; i < d; ++i)
        h_(dims[static_cast<size_t>(i)], dims[static_cast<size_t>(j)]) = hk(i, j);
    if (spec_.coupling == 0.0) block_h_.push_back(std::move(hk));
  }
  if (spec_.coupling > 0.0) {
    Rng coupling_rng(spec_.task_seed, kCouplingStream);
    for (Index j = 0; j < m; ++j)
      for (Index i = j + 1; i < m; ++i) {
        if (partition_.same_block(static_cast<int>(i), static_cast<int>(j))) continue;
        h_(i, j) += spec_.coupling * coupling_rng.uniform();
        h_(j, i) = h_(i, j);
      }
  }
  const Eigen::LLT<MatrixD> llt(h_);
  if (llt.info() != Eigen::Success) {
    const std::string name = base_id(spec_.m, spec_.k);
    if (spec_.coupling > 0.0)
      throw Error(name + ": coupling " + format_double(spec_.coupling) +
                  " is too large: H is not positive definite (use a smaller coupling)");
    throw Error(name + ": H is not positive definite for task seed " +
                std::to_string(spec_.task_seed) + " (try another seed)");
  }

  if (spec_.zero_state) {
    w_ = MatrixD::Zero(m, m);
  } else {
    Rng target_rng(spec_.task_seed, kTargetStream);
    const double scale = 1.0 / std::sqrt(static_cast<double>(m));
    w_.resize(m, m);
    for (Index j = 0; j < m; ++j)
      for (Index i = 0; i < m; ++i) w_(i, j) = target_rng.normal() * scale;
  }
}

double QuadraticTask::reward(const Eigen::Ref<const VectorD>& s,
                             const Eigen::Ref<const VectorD>& a) const {
  VectorD diff, h_diff;
  return reward(s, a, diff, h_diff);
}

double QuadraticTask::reward(const Eigen::Ref<const VectorD>& s, const Eigen::Ref<const VectorD>& a,
                             VectorD& diff, VectorD& h_diff) const {
  diff.resize(a.size());
  h_diff.resize(a.size());
  diff = a;
  if (!spec_.zero_state) diff.noalias() -= w_ * s;  // W = 0 there
  if (block_h_.empty()) {
    h_diff.noalias() = h_ * diff;
    return -diff.dot(h_diff) / static_cast<double>(spec_.m);
  }
  double form = 0.0;
  for (int k = 0; k < partition_.num_blocks(); ++k) {
    const auto& dims = partition_.block(k);
    const MatrixD& hk = block_h_[static_cast<size_t>(k)];
    for (size_t j = 0; j < dims.size(); ++j) {
      double row = 0.0;
      for (size_t i = 0; i < dims.size(); ++i)
        row += hk(static_cast<Index>(i), static_cast<Index>(j)) * diff(dims[i]);
      form += diff(dims[j]) * row;
    }
  }
  return -form / static_cast<double>(spec_.m);
}

std::shared_ptr<const QuadraticTask> QuadraticTask::shared(const QuadraticSpec& spec) {
  using Key = std::tuple<int, int, std::uint64_t, double, bool, int, double>;
  static std::mutex mutex;
  static std::map<Key, std::weak_ptr<const QuadraticTask>> tasks;
  const Key key{spec.m,          spec.k,       spec.task_seed, spec.coupling,
                spec.zero_state, spec.horizon, spec.bound};
  const std::lock_guard lock(mutex);
  std::erase_if(tasks, [](const auto& entry) { return entry.second.expired(); });
  if (auto found = tasks.find(key); found != tasks.end()) return found->second.lock();
  auto task = std::make_shared<const QuadraticTask>(spec);
  tasks.emplace(key, task);
  return task;
}

double QuadraticTask::expected_reward(const Eigen::Ref<const VectorD>& s,
                                      const Eigen::Ref<const VectorD>& mu,
                                      const Eigen::Ref<const MatrixD>& l) const {
  const VectorD d = mu - w_ * s;
  // tr(H L L^T) = sum_ij (H L)_ij L_ij
  const double trace = (h_ * l).cwiseProduct(l).sum();
  return -(d.dot(h_ * d) + trace) / static_cast<double>(spec_.m);
}

void QuadraticTask::expected_reward_grad(const Eigen::Ref<const VectorD>& s,
                                         const Eigen::Ref<const VectorD>& mu,
                                         const Eigen::Ref<const MatrixD>& l, VectorD& d_mu,
                                         MatrixD& d_l) const {
  const double scale = -2.0 / static_cast<double>(spec_.m);
  d_mu.noalias() = h_ * (mu - w_ * s);
  d_mu *= scale;
  d_l.noalias() = h_ * l;
  d_l *= scale;
}

QuadraticEnv::QuadraticEnv(const QuadraticSpec& spec) : task_(QuadraticTask::shared(spec)) {
  const Index m = task_->m();
  low_ = VectorD::Constant(m, -spec.bound);
  high_ = VectorD::Constant(m, spec.bound);
  state_ = VectorD::Zero(m);
  diff_ = VectorD::Zero(m);
  h_diff_ = VectorD::Zero(m);
  clipped_ = VectorD::Zero(m);
}

std::string QuadraticEnv::id() const {
  const QuadraticSpec& spec = task_->spec();
  const QuadraticSpec defaults;
  std::vector<std::string> options;
  if (spec.task_seed != defaults.task_seed)
    options.push_back("seed=" + std::to_string(spec.task_seed));
  if (spec.coupling != defaults.coupling)
    options.push_back("coupling=" + format_double(spec.coupling));
  if (spec.zero_state != defaults.zero_state) options.emplace_back("state=zero");
  if (spec.horizon != defaults.horizon)
    options.push_back("horizon=" + std::to_string(spec.horizon));
  if (spec.bound != defaults.bound) options.push_back("bound=" + format_double(spec.bound));
  std::string id = base_id(spec.m, spec.k);
  for (size_t i = 0; i < options.size(); ++i) id += (i == 0 ? ":" : ",") + options[i];
  return id;
}

void QuadraticEnv::draw_state() {
  if (task_->spec().zero_state) {
    state_.setZero();
    return;
  }
  for (Index i = 0; i < state_.size(); ++i) state_(i) = rng_.normal();
}

void QuadraticEnv::reset(std::uint64_t seed, std::span<double> obs) {
  POSA_REQUIRE(static_cast<Index>(obs.size()) == obs_dim(),
               id() + ": observation buffer has " + std::to_string(obs.size()) +
                   " values, expected " + std::to_string(obs_dim()));
  rng_ = Rng(seed);
  steps_ = 0;
  active_ = true;
  draw_state();
  Eigen::Map<VectorD>(obs.data(), obs_dim()) = state_;
}

StepResult QuadraticEnv::step(std::span<const double> action, std::span<double> obs) {
  POSA_REQUIRE(active_, id() + (steps_ == 0 ? ": step() before reset()"
                                            : ": step() after the episode ended; call reset()"));
  const Index m = act_dim();
  POSA_REQUIRE(static_cast<Index>(obs.size()) == m, id() + ": observation buffer has " +
                                                        std::to_string(obs.size()) +
                                                        " values, expected " + std::to_string(m));
  validate_and_clip(*this, action, std::span<double>(clipped_.data(), static_cast<size_t>(m)));
  StepResult result;
  result.reward = task_->reward(state_, clipped_, diff_, h_diff_);
  ++steps_;
  draw_state();
  Eigen::Map<VectorD>(obs.data(), m) = state_;
  result.truncated = steps_ >= horizon();
  if (result.truncated) active_ = false;
  return result;
}

void QuadraticEnv::save_state(io::ByteWriter& out) const {
  out.put_string(id());
  out.put<std::int32_t>(steps_);
  out.put<std::uint8_t>(active_ ? 1 : 0);
  out.put_matrix(state_);
  io::put_rng(out, rng_);
}

void QuadraticEnv::load_state(io::ByteReader& in) {
  const std::string saved = in.get_string();
  POSA_REQUIRE(saved == id(), in.what() + ": saved state of " + saved + ", expected " + id());
  const auto steps = in.get<std::int32_t>();
  const bool active = in.get<std::uint8_t>() != 0;
  VectorD state = in.get_matrix<double>(obs_dim(), 1, "quadratic state");
  io::get_rng(in, rng_);
  steps_ = steps;
  active_ = active;
  state_ = std::move(state);
}

}  // namespace posa::env
