#include "posa/env/check.hpp"

#include <cmath>
#include <cstring>
#include <exception>
#include <limits>
#include <sstream>

#include "posa/core/rng.hpp"
#include "posa/io/bytes.hpp"

namespace posa::env {
namespace {

constexpr double kSentinel = 1234.5678;  // after the observation: must stay untouched

// Draws actions within the task's bounds; one seed, one sequence.
class ActionDraw {
 public:
  ActionDraw(const Env& env, std::uint64_t seed)
      : low_(env.action_low()), high_(env.action_high()), rng_(seed, 17) {}
  VectorD next() {
    VectorD a(low_.size());
    for (Index i = 0; i < a.size(); ++i) {
      const bool bounded = std::isfinite(low_[i]) && std::isfinite(high_[i]);
      a[i] = bounded ? rng_.uniform(low_[i], high_[i]) : rng_.normal();
    }
    return a;
  }

 private:
  VectorD low_, high_;
  Rng rng_;
};

struct StepRecord {
  std::vector<double> obs;
  StepResult result;
  int elapsed = 0;
};

struct Episode {
  std::vector<double> first_obs;
  std::vector<StepRecord> steps;
};

// Faults seen while playing, whichever check's episode met them.
struct Findings {
  std::string unwritten_or_nonfinite;
  std::string both_flags;
};

std::string at_step(int t) {
  return t == 0 ? "after reset" : "at step " + std::to_string(t);
}

// Observation into a buffer of NaNs with a sentinel behind it, so that a
// value left unwritten, or one written past obs_dim, shows.
std::vector<double> observed(Env& env, int t, Findings& f, const auto& produce) {
  std::vector<double> buffer(static_cast<std::size_t>(env.obs_dim()) + 1,
                             std::numeric_limits<double>::quiet_NaN());
  buffer.back() = kSentinel;
  produce(std::span<double>(buffer.data(), buffer.size() - 1));
  if (f.unwritten_or_nonfinite.empty()) {
    if (buffer.back() != kSentinel) f.unwritten_or_nonfinite = "writes past obs_dim " + at_step(t);
    for (std::size_t i = 0; i + 1 < buffer.size() && f.unwritten_or_nonfinite.empty(); ++i)
      if (!std::isfinite(buffer[i]))
        f.unwritten_or_nonfinite =
            "observation " + std::to_string(i) + " not written or not finite " + at_step(t);
  }
  buffer.pop_back();
  return buffer;
}

StepRecord step_once(Env& env, const VectorD& action, int t, Findings& f) {
  StepRecord r;
  r.obs = observed(env, t, f, [&](std::span<double> obs) {
    r.result = env.step(
        std::span<const double>(action.data(), static_cast<std::size_t>(action.size())), obs);
  });
  r.elapsed = env.elapsed_steps();
  if (f.unwritten_or_nonfinite.empty() && !std::isfinite(r.result.reward))
    f.unwritten_or_nonfinite = "reward not finite " + at_step(t);
  if (f.both_flags.empty() && r.result.terminated && r.result.truncated)
    f.both_flags = "both set " + at_step(t);
  return r;
}

// Resets with `seed` and steps with the draws of `action_seed` until the
// episode ends or `max_steps` steps.
Episode play(Env& env, std::uint64_t seed, std::uint64_t action_seed, int max_steps, Findings& f) {
  Episode e;
  e.first_obs = observed(env, 0, f, [&](std::span<double> obs) { env.reset(seed, obs); });
  ActionDraw draw(env, action_seed);
  for (int t = 1; t <= max_steps; ++t) {
    e.steps.push_back(step_once(env, draw.next(), t, f));
    const StepResult& r = e.steps.back().result;
    if (r.terminated || r.truncated) break;
  }
  return e;
}

bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

bool same_step(const StepRecord& a, const StepRecord& b) {
  return same_bits(a.obs, b.obs) &&
         std::memcmp(&a.result.reward, &b.result.reward, sizeof(double)) == 0 &&
         a.result.terminated == b.result.terminated && a.result.truncated == b.result.truncated &&
         a.elapsed == b.elapsed;
}

// "" when the two episodes agree bit for bit, else where they first differ.
std::string first_difference(const Episode& a, const Episode& b) {
  if (!same_bits(a.first_obs, b.first_obs)) return "the observations after reset differ";
  const std::size_t n = std::min(a.steps.size(), b.steps.size());
  for (std::size_t t = 0; t < n; ++t)
    if (!same_step(a.steps[t], b.steps[t])) return "they differ at step " + std::to_string(t + 1);
  if (a.steps.size() != b.steps.size())
    return "one ends after " + std::to_string(n) + " steps, the other does not";
  return "";
}

CheckResult pass(std::string name, std::string detail = "") {
  return {std::move(name), Verdict::kPass, std::move(detail)};
}
CheckResult fail(std::string name, std::string detail) {
  return {std::move(name), Verdict::kFail, std::move(detail)};
}
CheckResult skip(std::string name, std::string detail) {
  return {std::move(name), Verdict::kSkip, std::move(detail)};
}

// --- the checks --------------------------------------------------------------

std::string size_fault(const Env& e) {
  if (e.id().empty()) return "id() is empty";
  if (e.obs_dim() < 1) return "obs_dim is " + std::to_string(e.obs_dim());
  if (e.act_dim() < 1) return "act_dim is " + std::to_string(e.act_dim());
  if (e.horizon() < 1) return "horizon is " + std::to_string(e.horizon());
  if (e.action_low().size() != e.act_dim() || e.action_high().size() != e.act_dim())
    return "action bounds have " + std::to_string(e.action_low().size()) + " and " +
           std::to_string(e.action_high().size()) + " entries, act_dim is " +
           std::to_string(e.act_dim());
  for (Index i = 0; i < e.act_dim(); ++i)
    if (std::isnan(e.action_low()[i]) || std::isnan(e.action_high()[i]) ||
        e.action_low()[i] > e.action_high()[i])
      return "action dim " + std::to_string(i) + " has bounds [" +
             std::to_string(e.action_low()[i]) + ", " + std::to_string(e.action_high()[i]) + "]";
  const double g = e.default_discount();
  if (!(g >= 0.0 && g <= 1.0)) return "default_discount is " + std::to_string(g);
  return "";
}

CheckResult check_sizes(const EnvFactory& make) {
  const std::string name = "sizes and bounds";
  const auto a = make();
  const auto b = make();
  if (std::string fault = size_fault(*a); !fault.empty()) return fail(name, fault);
  if (a->obs_dim() != b->obs_dim() || a->act_dim() != b->act_dim() || a->horizon() != b->horizon())
    return fail(name, "two instances report different sizes");
  return pass(name, "obs " + std::to_string(a->obs_dim()) + ", act " +
                        std::to_string(a->act_dim()) + ", horizon " + std::to_string(a->horizon()));
}

CheckResult check_reproducible(const EnvFactory& make, const CheckOptions& o, Findings& f) {
  const std::string name = "reset is reproducible";
  const auto a = make();
  const auto b = make();
  const Episode first = play(*a, o.seed, o.seed, o.compare_steps, f);
  const Episode other = play(*b, o.seed, o.seed, o.compare_steps, f);
  if (std::string d = first_difference(first, other); !d.empty())
    return fail(name, "two instances, one seed: " + d);
  const Episode again = play(*a, o.seed, o.seed, o.compare_steps, f);
  if (std::string d = first_difference(first, again); !d.empty())
    return fail(name, "a second reset with the same seed: " + d);
  return pass(name, std::to_string(first.steps.size()) + " steps compared");
}

// A fault of the step counter or the time limit in one episode, "" if none.
std::string horizon_fault(const Episode& e, int horizon) {
  for (std::size_t i = 0; i < e.steps.size(); ++i) {
    const int t = static_cast<int>(i) + 1;
    const StepRecord& s = e.steps[i];
    if (s.elapsed != t)
      return "elapsed_steps is " + std::to_string(s.elapsed) + " after " + std::to_string(t) +
             " steps";
    if (s.result.truncated && t < horizon)
      return "truncated at step " + std::to_string(t) + " of " + std::to_string(horizon);
    if (t == horizon && !s.result.truncated && !s.result.terminated)
      return "the episode goes on at the horizon (step " + std::to_string(t) + ")";
  }
  return "";
}

CheckResult check_truncation(const EnvFactory& make, const CheckOptions& o, Findings& f) {
  const std::string name = "truncation at the horizon";
  const auto env = make();
  const int horizon = env->horizon();
  if (horizon > o.max_horizon)
    return skip(name, "horizon " + std::to_string(horizon) + " is longer than " +
                          std::to_string(o.max_horizon));
  std::size_t longest = 0;
  for (int e = 0; e < o.episodes; ++e) {
    const Episode ep = play(*env, o.seed + 1 + e, o.seed + 1 + e, horizon, f);
    if (std::string fault = horizon_fault(ep, horizon); !fault.empty()) return fail(name, fault);
    longest = std::max(longest, ep.steps.size());
    if (static_cast<int>(ep.steps.size()) == horizon && ep.steps.back().result.truncated)
      return pass(name, "truncated at step " + std::to_string(horizon));
  }
  return skip(name, "every episode tried (" + std::to_string(o.episodes) +
                        ") terminated before the horizon; the longest lasted " +
                        std::to_string(longest) + " of " + std::to_string(horizon) + " steps");
}

CheckResult check_state(const EnvFactory& make, const CheckOptions& o, Findings& f) {
  const std::string name = "state save and load";
  const auto probe = make();
  const Episode full = play(*probe, o.seed, o.seed, o.compare_steps, f);
  // Save a few steps in, but before the episode ends.
  const int prefix = std::max(0, std::min<int>(5, static_cast<int>(full.steps.size()) - 1));
  const auto a = make();
  std::vector<double> obs(static_cast<std::size_t>(a->obs_dim()));
  a->reset(o.seed, obs);
  ActionDraw draw(*a, o.seed);
  for (int t = 1; t <= prefix; ++t) step_once(*a, draw.next(), t, f);
  io::ByteWriter out;
  try {
    a->save_state(out);
  } catch (const std::exception& e) {
    return fail(name, std::string("save_state: ") + e.what());
  }
  const auto b = make();
  io::ByteReader in(out.bytes(), "the saved state");
  try {
    b->load_state(in);
  } catch (const std::exception& e) {
    return fail(name, std::string("load_state: ") + e.what());
  }
  for (int t = prefix + 1; t <= prefix + o.compare_steps; ++t) {
    const VectorD action = draw.next();
    const StepRecord sa = step_once(*a, action, t, f);
    const StepRecord sb = step_once(*b, action, t, f);
    if (!same_step(sa, sb))
      return fail(name, "saved after step " + std::to_string(prefix) +
                            ", the loaded copy differs at step " + std::to_string(t));
    if (sa.result.terminated || sa.result.truncated) break;
  }
  return pass(name, "saved after step " + std::to_string(prefix));
}

// Whether stepping `action` from a fresh reset is refused with an exception.
bool refused(const EnvFactory& make, const CheckOptions& o, const std::vector<double>& action) {
  const auto env = make();
  std::vector<double> obs(static_cast<std::size_t>(env->obs_dim()));
  env->reset(o.seed, obs);
  try {
    env->step(action, obs);
  } catch (const std::exception&) {
    return true;
  }
  return false;
}

CheckResult check_bad_actions(const EnvFactory& make, const CheckOptions& o) {
  const std::string name = "bad actions refused";
  const auto env = make();
  const auto m = static_cast<std::size_t>(env->act_dim());
  std::vector<double> mid(m);
  for (std::size_t i = 0; i < m; ++i) {
    const double lo = env->action_low()[static_cast<Index>(i)],
                 hi = env->action_high()[static_cast<Index>(i)];
    mid[i] = std::isfinite(lo) && std::isfinite(hi) ? 0.5 * (lo + hi) : 0.0;
  }
  std::vector<std::pair<std::string, std::vector<double>>> cases;
  cases.emplace_back("one value too many", mid);
  cases.back().second.push_back(0.0);
  cases.emplace_back("one value too few", std::vector<double>(mid.begin(), mid.end() - 1));
  cases.emplace_back("NaN", mid);
  cases.back().second.front() = std::numeric_limits<double>::quiet_NaN();
  cases.emplace_back("infinity", mid);
  cases.back().second.back() = std::numeric_limits<double>::infinity();
  std::string accepted;
  for (const auto& [what, action] : cases)
    if (!refused(make, o, action)) accepted += (accepted.empty() ? "" : ", ") + what;
  if (!accepted.empty()) return fail(name, "accepted an action with " + accepted);
  return pass(name, "wrong sizes, NaN and infinity");
}

CheckResult check_clipping(const EnvFactory& make, const CheckOptions& o, Findings& f) {
  const std::string name = "actions clipped";
  const auto a = make();
  const auto b = make();
  const VectorD& lo = a->action_low();
  const VectorD& hi = a->action_high();
  if (!lo.allFinite() || !hi.allFinite()) return skip(name, "some action bounds are infinite");
  std::vector<double> obs(static_cast<std::size_t>(a->obs_dim()));
  a->reset(o.seed, obs);
  b->reset(o.seed, obs);
  for (int t = 1; t <= std::min(o.compare_steps, 20); ++t) {
    VectorD bound(lo.size()), beyond(lo.size());
    for (Index i = 0; i < lo.size(); ++i) {
      const bool up = (i + t) % 2 == 0;
      bound[i] = up ? hi[i] : lo[i];
      beyond[i] = up ? hi[i] + 1.0 + std::abs(hi[i]) : lo[i] - 1.0 - std::abs(lo[i]);
    }
    const StepRecord sa = step_once(*a, beyond, t, f);
    const StepRecord sb = step_once(*b, bound, t, f);
    if (!same_step(sa, sb))
      return fail(name, "an action beyond the bounds acts differently from the bound at step " +
                            std::to_string(t));
    if (sa.result.terminated || sa.result.truncated) break;
  }
  return pass(name);
}

CheckResult check_partition(const EnvFactory& make) {
  const std::string name = "true partition";
  const auto env = make();
  const std::optional<Partition> p = env->true_partition();
  if (!p) return skip(name, "the task gives none");
  if (p->num_dims() != env->act_dim())
    return fail(name, "it covers " + std::to_string(p->num_dims()) +
                          " dimensions, the action has " + std::to_string(env->act_dim()));
  return pass(name, p->to_string());
}

CheckResult from_findings(const std::string& name, const std::string& found) {
  return found.empty() ? pass(name) : fail(name, found);
}

// Runs one check; an exception the task throws fails it.
template <class F>
CheckResult guarded(const std::string& name, F&& run) {
  try {
    return run();
  } catch (const std::exception& e) {
    return fail(name, std::string("threw: ") + e.what());
  }
}

}  // namespace

const std::vector<std::string>& check_names() {
  static const std::vector<std::string> names{
      "sizes and bounds",          "reset is reproducible",    "observations finite",
      "truncation at the horizon", "terminated xor truncated", "state save and load",
      "bad actions refused",       "actions clipped",          "true partition"};
  return names;
}

const char* verdict_name(Verdict v) {
  switch (v) {
    case Verdict::kPass:
      return "pass";
    case Verdict::kFail:
      return "FAIL";
    case Verdict::kSkip:
      return "skip";
  }
  return "?";
}

bool CheckReport::passed() const {
  for (const auto& c : checks)
    if (c.verdict == Verdict::kFail) return false;
  return true;
}

std::vector<std::string> CheckReport::failures() const {
  std::vector<std::string> out;
  for (const auto& c : checks)
    if (c.verdict == Verdict::kFail) out.push_back(c.name);
  return out;
}

CheckReport check_env(const EnvFactory& make, const CheckOptions& o) {
  const std::vector<std::string>& names = check_names();
  CheckReport report;
  try {
    report.id = make()->id();
  } catch (const std::exception& e) {
    report.checks.push_back(fail(names[0], std::string("the task cannot be made: ") + e.what()));
    return report;
  }
  report.checks.push_back(guarded(names[0], [&] { return check_sizes(make); }));
  if (report.checks[0].verdict == Verdict::kFail) {
    for (std::size_t i = 1; i < names.size(); ++i)
      report.checks.push_back(skip(names[i], "not run: the sizes are wrong"));
    return report;
  }
  Findings found;
  CheckResult reproducible = guarded(names[1], [&] { return check_reproducible(make, o, found); });
  CheckResult truncation = guarded(names[3], [&] { return check_truncation(make, o, found); });
  CheckResult state = guarded(names[5], [&] { return check_state(make, o, found); });
  CheckResult bad = guarded(names[6], [&] { return check_bad_actions(make, o); });
  CheckResult clipped = guarded(names[7], [&] { return check_clipping(make, o, found); });
  report.checks = {report.checks[0],
                   std::move(reproducible),
                   from_findings(names[2], found.unwritten_or_nonfinite),
                   std::move(truncation),
                   from_findings(names[4], found.both_flags),
                   std::move(state),
                   std::move(bad),
                   std::move(clipped),
                   guarded(names[8], [&] { return check_partition(make); })};
  return report;
}

}  // namespace posa::env
