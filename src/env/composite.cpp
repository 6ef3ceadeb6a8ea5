#include "posa/env/composite.hpp"

#include "posa/core/error.hpp"
#include "posa/core/rng.hpp"
#include "posa/io/bytes.hpp"

namespace posa::env {
namespace {

constexpr std::uint64_t kCopyResetStream = 0xC1;

Partition copies_partition(const std::vector<std::unique_ptr<Env>>& copies) {
  POSA_REQUIRE(!copies.empty(), "a composite task needs at least one copy");
  std::vector<std::vector<int>> blocks;
  int offset = 0;
  for (const auto& c : copies) {
    const auto m = static_cast<int>(c->act_dim());
    const Partition inner = c->true_partition().value_or(Partition::single_block(m));
    for (const auto& b : inner.blocks()) {
      std::vector<int> shifted;
      for (int d : b) shifted.push_back(d + offset);
      blocks.push_back(std::move(shifted));
    }
    offset += m;
  }
  return Partition(offset, std::move(blocks));
}

}  // namespace

CompositeEnv::CompositeEnv(std::vector<std::unique_ptr<Env>> copies, bool independent)
    : copies_(std::move(copies)),
      partition_(copies_partition(copies_)),
      independent_(independent),
      reset_seeds_(0, kCopyResetStream) {
  for (const auto& c : copies_) {
    obs_dim_ += c->obs_dim();
    act_dim_ += c->act_dim();
  }
  low_.resize(act_dim_);
  high_.resize(act_dim_);
  Index offset = 0;
  for (const auto& c : copies_) {
    low_.segment(offset, c->act_dim()) = c->action_low();
    high_.segment(offset, c->act_dim()) = c->action_high();
    offset += c->act_dim();
  }
  clipped_ = VectorD::Zero(act_dim_);
}

std::optional<std::vector<std::vector<int>>> CompositeEnv::observation_blocks() const {
  std::vector<std::vector<int>> blocks;
  int offset = 0;
  for (const auto& c : copies_) {
    const auto n = static_cast<int>(c->obs_dim());
    const auto inner_blocks =
        c->true_partition().has_value() ? c->true_partition()->num_blocks() : 1;
    std::vector<std::vector<int>> inner;
    if (auto own = c->observation_blocks()) {
      inner = std::move(*own);
    } else if (inner_blocks == 1) {
      inner.emplace_back();
      for (int d = 0; d < n; ++d) inner.back().push_back(d);
    } else {
      return std::nullopt;
    }
    for (auto& b : inner) {
      for (int& d : b) d += offset;
      blocks.push_back(std::move(b));
    }
    offset += n;
  }
  return blocks;
}

std::string CompositeEnv::id() const {
  return std::to_string(copies_.size()) + "x-" + copies_.front()->id();
}

std::vector<RenderView> CompositeEnv::render_views() {
  std::vector<RenderView> views;
  for (auto& c : copies_) {
    const std::vector<RenderView> v = c->render_views();
    views.insert(views.end(), v.begin(), v.end());
  }
  return views;
}

void CompositeEnv::reset(std::uint64_t seed, std::span<double> obs) {
  Rng seeds(seed, 0xC0);
  std::size_t o = 0;
  for (auto& c : copies_) {
    const auto n = static_cast<std::size_t>(c->obs_dim());
    c->reset(seeds.next_u64(), obs.subspan(o, n));
    o += n;
  }
  reset_seeds_ = Rng(seed, kCopyResetStream);
  steps_ = 0;
  copy_resets_ = 0;
}

StepResult CompositeEnv::step(std::span<const double> action, std::span<double> obs) {
  // Validate against the whole action first, so the message names the
  // composite and the dim in its numbering.
  validate_and_clip(*this, action, {clipped_.data(), static_cast<std::size_t>(act_dim_)});
  StepResult total;
  std::size_t o = 0, a = 0;
  for (auto& c : copies_) {
    const auto n = static_cast<std::size_t>(c->obs_dim());
    const auto m = static_cast<std::size_t>(c->act_dim());
    const StepResult r = c->step({clipped_.data() + a, m}, obs.subspan(o, n));
    total.reward += r.reward;
    if (independent_ && (r.terminated || r.truncated)) {
      c->reset(reset_seeds_.next_u64(), obs.subspan(o, n));
      ++copy_resets_;
    } else {
      total.terminated = total.terminated || r.terminated;
    }
    o += n;
    a += m;
  }
  ++steps_;
  total.truncated = !total.terminated && steps_ >= horizon();
  return total;
}

// (Independent copies add their reset stream and count after the steps;
// the default layout is unchanged, so older checkpoints still load.)
void CompositeEnv::save_state(io::ByteWriter& out) const {
  out.put<std::int32_t>(steps_);
  if (independent_) {
    io::put_rng(out, reset_seeds_);
    out.put<std::int32_t>(copy_resets_);
  }
  for (const auto& c : copies_) c->save_state(out);
}

void CompositeEnv::load_state(io::ByteReader& in) {
  steps_ = in.get<std::int32_t>();
  if (independent_) {
    io::get_rng(in, reset_seeds_);
    copy_resets_ = in.get<std::int32_t>();
  }
  for (auto& c : copies_) c->load_state(in);
}

}  // namespace posa::env
