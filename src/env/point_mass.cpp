#include "posa/env/point_mass.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include "option_text.hpp"
#include "posa/core/error.hpp"
#include "posa/core/rng.hpp"
#include "posa/io/bytes.hpp"

namespace posa::env {
namespace {

constexpr const char* kPointMassOptions = "collision, radius, horizon";
constexpr int kMaxAgents = 1000;

std::string base_id(int n) {
  return "PointMass-n" + std::to_string(n);
}

using detail::format_double;
using detail::parse_number;

void apply_option(const std::string& id, const std::string& key, const std::string& value,
                  PointMassSpec& spec) {
  const auto bad = [&](const std::string& what) {
    return Error(id + ": option " + key + "='" + value + "' is invalid: " + what);
  };
  if (key == "collision") {
    if (!parse_number(value, spec.collision) || !std::isfinite(spec.collision) ||
        spec.collision < 0.0)
      throw bad("expected a finite number >= 0");
  } else if (key == "radius") {
    if (!parse_number(value, spec.radius) || !std::isfinite(spec.radius) || spec.radius <= 0.0)
      throw bad("expected a finite number > 0");
  } else if (key == "horizon") {
    if (!parse_number(value, spec.horizon) || spec.horizon <= 0)
      throw bad("expected a positive integer");
  } else {
    throw Error(id + ": unknown option '" + key + "' (known: " + kPointMassOptions + ")");
  }
}

// The options after the id's colon, then `args` over them.
EnvArgs collect_options(const std::string& id, const std::string& name, const EnvArgs& args) {
  EnvArgs options;
  const size_t colon = id.find(':');
  if (colon != std::string::npos) {
    const std::string text = id.substr(colon + 1);
    size_t start = 0;
    while (start <= text.size()) {
      size_t end = text.find(',', start);
      if (end == std::string::npos) end = text.size();
      const std::string item = text.substr(start, end - start);
      const size_t eq = item.find('=');
      POSA_REQUIRE(eq != std::string::npos && eq > 0,
                   name + ": option '" + item + "' in '" + id + "' is not of the form key=value");
      options[item.substr(0, eq)] = item.substr(eq + 1);
      start = end + 1;
    }
  }
  for (const auto& [key, value] : args) options[key] = value;
  return options;
}

}  // namespace

const char* point_mass_options_help() {
  return "collision=<c >= 0> penalty coefficient for pairs of agents closer than the radius "
         "(default 0: independent agents); radius=<r > 0> collision radius (default 0.2); "
         "horizon=<steps > 0> (default 50)";
}

PointMassSpec parse_point_mass(const std::string& id, const EnvArgs& args) {
  const std::string base = id.substr(0, id.find(':'));
  const std::string form = "'" + base + "' is not of the form PointMass-n<N> (e.g. PointMass-n20)";
  const std::string prefix = "PointMass-n";
  POSA_REQUIRE(base.compare(0, prefix.size(), prefix) == 0 && base.size() > prefix.size(), form);
  const std::string digits = base.substr(prefix.size());
  POSA_REQUIRE(
      std::all_of(digits.begin(), digits.end(), [](char c) { return c >= '0' && c <= '9'; }), form);
  PointMassSpec spec;
  POSA_REQUIRE(parse_number(digits, spec.agents) && spec.agents >= 1 && spec.agents <= kMaxAgents,
               base + ": N must be 1.." + std::to_string(kMaxAgents));
  const std::string name = base_id(spec.agents);
  for (const auto& [key, value] : collect_options(id, name, args))
    apply_option(name, key, value, spec);
  return spec;
}

PointMassEnv::PointMassEnv(const PointMassSpec& spec) : spec_(spec) {
  POSA_REQUIRE(spec_.agents >= 1 && spec_.agents <= kMaxAgents,
               "PointMass: N must be 1.." + std::to_string(kMaxAgents) + " (got " +
                   std::to_string(spec_.agents) + ")");
  POSA_REQUIRE(std::isfinite(spec_.collision) && spec_.collision >= 0.0,
               base_id(spec_.agents) + ": collision must be a finite number >= 0");
  POSA_REQUIRE(std::isfinite(spec_.radius) && spec_.radius > 0.0,
               base_id(spec_.agents) + ": radius must be a finite number > 0");
  POSA_REQUIRE(spec_.horizon > 0, base_id(spec_.agents) + ": horizon must be a positive integer");
  const Index n = spec_.agents;
  low_ = VectorD::Constant(2 * n, -1.0);
  high_ = VectorD::Constant(2 * n, 1.0);
  clipped_ = VectorD::Zero(2 * n);
  pos_ = MatrixD::Zero(2, n);
  goal_ = MatrixD::Zero(2, n);
  penalty_ = VectorD::Zero(n);
  exited_.assign(static_cast<size_t>(n), 0);
}

std::string PointMassEnv::id() const {
  const PointMassSpec defaults;
  std::vector<std::string> options;
  if (spec_.collision != defaults.collision)
    options.push_back("collision=" + format_double(spec_.collision));
  if (spec_.radius != defaults.radius) options.push_back("radius=" + format_double(spec_.radius));
  if (spec_.horizon != defaults.horizon)
    options.push_back("horizon=" + std::to_string(spec_.horizon));
  std::string id = base_id(spec_.agents);
  for (size_t i = 0; i < options.size(); ++i) {
    id += i == 0 ? ':' : ',';
    id += options[i];
  }
  return id;
}

std::optional<Partition> PointMassEnv::true_partition() const {
  std::vector<std::vector<int>> blocks(static_cast<size_t>(spec_.agents));
  for (int i = 0; i < spec_.agents; ++i) blocks[static_cast<size_t>(i)] = {2 * i, 2 * i + 1};
  return Partition(2 * spec_.agents, std::move(blocks));
}

std::optional<std::vector<std::vector<int>>> PointMassEnv::observation_blocks() const {
  std::vector<std::vector<int>> blocks(static_cast<size_t>(spec_.agents));
  for (int i = 0; i < spec_.agents; ++i)
    for (int k = 0; k < 5; ++k) blocks[static_cast<size_t>(i)].push_back(5 * i + k);
  return blocks;
}

void PointMassEnv::write_obs(std::span<double> obs) const {
  for (Index i = 0; i < pos_.cols(); ++i) {
    double* o = obs.data() + 5 * i;
    o[0] = pos_(0, i);
    o[1] = pos_(1, i);
    o[2] = goal_(0, i) - pos_(0, i);
    o[3] = goal_(1, i) - pos_(1, i);
    o[4] = exited_[static_cast<size_t>(i)] != 0 ? 1.0 : 0.0;
  }
}

void PointMassEnv::reset(std::uint64_t seed, std::span<double> obs) {
  POSA_REQUIRE(static_cast<Index>(obs.size()) == obs_dim(),
               id() + ": observation buffer has " + std::to_string(obs.size()) +
                   " values, expected " + std::to_string(obs_dim()));
  Rng rng(seed);
  for (Index i = 0; i < pos_.cols(); ++i) {
    pos_(0, i) = rng.uniform(-1.0, 1.0);
    pos_(1, i) = rng.uniform(-1.0, 1.0);
    do {
      goal_(0, i) = rng.uniform(-1.0, 1.0);
      goal_(1, i) = rng.uniform(-1.0, 1.0);
    } while ((goal_.col(i) - pos_.col(i)).norm() <= PointMassSpec::kTolerance);
  }
  std::fill(exited_.begin(), exited_.end(), std::uint8_t{0});
  remaining_ = spec_.agents;
  steps_ = 0;
  active_ = true;
  write_obs(obs);
}

void PointMassEnv::add_collision_penalties() {
  penalty_.setZero();
  const Index n = pos_.cols();
  for (Index i = 0; i < n; ++i) {
    if (exited_[static_cast<size_t>(i)] != 0) continue;
    for (Index j = i + 1; j < n; ++j) {
      if (exited_[static_cast<size_t>(j)] != 0) continue;
      const double d = (pos_.col(i) - pos_.col(j)).norm();
      if (d >= spec_.radius) continue;
      const double overlap = 1.0 - d / spec_.radius;
      penalty_(i) += overlap;
      penalty_(j) += overlap;
    }
  }
}

StepResult PointMassEnv::step(std::span<const double> action, std::span<double> obs) {
  POSA_REQUIRE(active_, id() + (steps_ == 0 ? ": step() before reset()"
                                            : ": step() after the episode ended; call reset()"));
  POSA_REQUIRE(static_cast<Index>(obs.size()) == obs_dim(),
               id() + ": observation buffer has " + std::to_string(obs.size()) +
                   " values, expected " + std::to_string(obs_dim()));
  validate_and_clip(*this, action,
                    std::span<double>(clipped_.data(), static_cast<size_t>(clipped_.size())));
  const Index n = pos_.cols();
  double distances = 0.0;
  for (Index i = 0; i < n; ++i) {
    if (exited_[static_cast<size_t>(i)] != 0) continue;
    const double cx = clipped_(2 * i), cy = clipped_(2 * i + 1);
    const double scale = PointMassSpec::kDt / std::max(1.0, std::hypot(cx, cy));
    pos_(0, i) += scale * cx;
    pos_(1, i) += scale * cy;
    const double d = std::hypot(pos_(0, i) - goal_(0, i), pos_(1, i) - goal_(1, i));
    if (d <= PointMassSpec::kTolerance) {
      exited_[static_cast<size_t>(i)] = 1;
      --remaining_;
    } else {
      distances += d;
    }
  }
  double penalties = 0.0;
  if (spec_.collision > 0.0 && remaining_ > 1) {
    add_collision_penalties();
    penalties = spec_.collision * penalty_.sum();
  }
  ++steps_;
  write_obs(obs);
  StepResult result;
  result.reward = -(distances + penalties) / static_cast<double>(n);
  result.terminated = remaining_ == 0;
  result.truncated = !result.terminated && steps_ >= spec_.horizon;
  if (result.terminated || result.truncated) active_ = false;
  return result;
}

void PointMassEnv::save_state(io::ByteWriter& out) const {
  out.put_string(id());
  out.put<std::int32_t>(steps_);
  out.put<std::uint8_t>(active_ ? 1 : 0);
  out.put_matrix(pos_);
  out.put_matrix(goal_);
  for (const std::uint8_t e : exited_) out.put<std::uint8_t>(e);
}

void PointMassEnv::load_state(io::ByteReader& in) {
  const std::string saved = in.get_string();
  POSA_REQUIRE(saved == id(), in.what() + ": saved state of " + saved + ", expected " + id());
  const auto steps = in.get<std::int32_t>();
  const bool active = in.get<std::uint8_t>() != 0;
  MatrixD pos = in.get_matrix<double>(2, spec_.agents, "point-mass positions");
  MatrixD goal = in.get_matrix<double>(2, spec_.agents, "point-mass goals");
  std::vector<std::uint8_t> exited(exited_.size());
  int remaining = 0;
  for (auto& e : exited) {
    e = in.get<std::uint8_t>() != 0 ? 1 : 0;
    remaining += e == 0 ? 1 : 0;
  }
  steps_ = steps;
  active_ = active;
  pos_ = std::move(pos);
  goal_ = std::move(goal);
  exited_ = std::move(exited);
  remaining_ = remaining;
}

}  // namespace posa::env
