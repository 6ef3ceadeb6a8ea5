#include "posa/env/mujoco/locomotion_options.hpp"

#include <charconv>
#include <cmath>
#include <system_error>
#include <vector>

#include "posa/core/error.hpp"

// The default values are the v4 task definitions, which are also Gymnasium
// v5's defaults, but for contact_cost_weight: 0, v4's reward, here
// (docs/ENVIRONMENTS.md, "Contact cost").

namespace posa::env {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// One option as given, for parsing and for the message when it is bad.
struct Value {
  const std::string& id;
  const std::string& key;
  const std::string& text;

  [[noreturn]] void fail(const std::string& what) const {
    throw Error(id + ": " + key + " must be " + what + ", got '" + text + "'");
  }
};

// A whole-string number (inf and -inf allowed, nan refused).
bool read_double(const std::string& text, double& out) {
  const char* end = text.data() + text.size();
  const auto result = std::from_chars(text.data(), end, out);
  return !text.empty() && result.ec == std::errc() && result.ptr == end && !std::isnan(out);
}

int positive_int(const Value& v) {
  int out = 0;
  const char* end = v.text.data() + v.text.size();
  const auto result = std::from_chars(v.text.data(), end, out);
  if (v.text.empty() || result.ec != std::errc() || result.ptr != end || out <= 0)
    v.fail("a positive integer");
  return out;
}

double finite(const Value& v) {
  double out = 0.0;
  if (!read_double(v.text, out) || !std::isfinite(out)) v.fail("a finite number");
  return out;
}

double non_negative(const Value& v) {
  double out = 0.0;
  if (!read_double(v.text, out) || !std::isfinite(out) || out < 0.0) v.fail("a finite number >= 0");
  return out;
}

// lo:hi with lo < hi; either end may be infinite.
Range range(const Value& v) {
  const auto colon = v.text.find(':');
  Range out;
  if (colon == std::string::npos || !read_double(v.text.substr(0, colon), out.lo) ||
      !read_double(v.text.substr(colon + 1), out.hi) || !(out.lo < out.hi))
    v.fail("two numbers lo:hi with lo < hi (e.g. 0.7:inf)");
  return out;
}

bool flag(const Value& v) {
  if (v.text == "true" || v.text == "1") return true;
  if (v.text != "false" && v.text != "0") v.fail("true or false");
  return false;
}

std::string path(const Value& v) {
  if (v.text.empty()) v.fail("a file path");
  return v.text;
}

// Shortest text that reads back as the same double ("inf" for infinity).
std::string show(double x) {
  char buf[64];
  const auto result = std::to_chars(buf, buf + sizeof buf, x);
  return {buf, result.ptr};
}

std::string show(const Range& r) {
  return show(r.lo) + ":" + show(r.hi);
}

using Options = LocomotionOptions;

struct Field {
  const char* key;
  const char* form;  // the value's form and meaning, for the help
  void (*set)(const Value& v, Options& o);
  std::string (*show)(const Options& o);
};

const std::vector<Field>& fields() {
  static const std::vector<Field> f{
      {"xml_file", "<path> MJCF model", [](const Value& v, Options& o) { o.xml_file = path(v); },
       [](const Options& o) { return o.xml_file; }},
      {"frame_skip", "<int > 0> simulator steps per step",
       [](const Value& v, Options& o) { o.frame_skip = positive_int(v); },
       [](const Options& o) { return std::to_string(o.frame_skip); }},
      {"forward_reward_weight", "<number> weight of the forward velocity",
       [](const Value& v, Options& o) { o.forward_reward_weight = finite(v); },
       [](const Options& o) { return show(o.forward_reward_weight); }},
      {"ctrl_cost_weight", "<number >= 0> weight of |u|^2",
       [](const Value& v, Options& o) { o.ctrl_cost_weight = non_negative(v); },
       [](const Options& o) { return show(o.ctrl_cost_weight); }},
      {"contact_cost_weight", "<number >= 0> weight of the contact cost, 0: none",
       [](const Value& v, Options& o) { o.contact_cost_weight = non_negative(v); },
       [](const Options& o) { return show(o.contact_cost_weight); }},
      {"healthy_reward", "<number> reward of a healthy step",
       [](const Value& v, Options& o) { o.healthy_reward = finite(v); },
       [](const Options& o) { return show(o.healthy_reward); }},
      {"healthy_z_range", "<lo:hi> healthy torso height",
       [](const Value& v, Options& o) { o.healthy_z_range = range(v); },
       [](const Options& o) { return show(o.healthy_z_range); }},
      {"healthy_angle_range", "<lo:hi> healthy torso angle",
       [](const Value& v, Options& o) { o.healthy_angle_range = range(v); },
       [](const Options& o) { return show(o.healthy_angle_range); }},
      {"healthy_state_range", "<lo:hi> healthy qpos (without x and z) and qvel",
       [](const Value& v, Options& o) { o.healthy_state_range = range(v); },
       [](const Options& o) { return show(o.healthy_state_range); }},
      {"reset_noise_scale", "<number >= 0> scale of the reset noise",
       [](const Value& v, Options& o) { o.reset_noise_scale = non_negative(v); },
       [](const Options& o) { return show(o.reset_noise_scale); }},
      {"terminate_when_unhealthy",
       "true|false end episodes when unhealthy, else pay the healthy reward only while healthy",
       [](const Value& v, Options& o) { o.terminate_when_unhealthy = flag(v); },
       [](const Options& o) { return std::string(o.terminate_when_unhealthy ? "true" : "false"); }},
  };
  return f;
}

const Field& field(const std::string& key) {
  for (const auto& f : fields())
    if (key == f.key) return f;
  throw Error("no locomotion option '" + key + "'");
}

struct Task {
  const char* id;
  const char* model_file;
  Options defaults;
  std::vector<std::string> keys;  // the options it takes, in the order of fields()
};

// What every task sets; a range the task does not take stays unbounded.
Options defaults(int frame_skip, double forward, double ctrl, double healthy, Range z,
                 double noise) {
  Options o;
  o.frame_skip = frame_skip;
  o.forward_reward_weight = forward;
  o.ctrl_cost_weight = ctrl;
  o.healthy_reward = healthy;
  o.healthy_z_range = z;
  o.reset_noise_scale = noise;
  return o;
}

Options hopper() {
  Options o = defaults(4, 1.0, 1e-3, 1.0, {0.7, kInf}, 5e-3);
  o.healthy_angle_range = {-0.2, 0.2};
  o.healthy_state_range = {-100.0, 100.0};
  return o;
}

Options walker2d() {
  Options o = defaults(4, 1.0, 1e-3, 1.0, {0.8, 2.0}, 5e-3);
  o.healthy_angle_range = {-1.0, 1.0};
  return o;
}

const std::vector<Task>& tasks() {
  static const std::vector<Task> t{
      {"Hopper-v4",
       "hopper.xml",
       hopper(),
       {"xml_file", "frame_skip", "forward_reward_weight", "ctrl_cost_weight", "healthy_reward",
        "healthy_z_range", "healthy_angle_range", "healthy_state_range", "reset_noise_scale",
        "terminate_when_unhealthy"}},
      {"Walker2d-v4",
       "walker2d.xml",
       walker2d(),
       {"xml_file", "frame_skip", "forward_reward_weight", "ctrl_cost_weight", "healthy_reward",
        "healthy_z_range", "healthy_angle_range", "reset_noise_scale", "terminate_when_unhealthy"}},
      {"HalfCheetah-v4",
       "half_cheetah.xml",
       defaults(5, 1.0, 0.1, 0.0, {}, 0.1),
       {"xml_file", "frame_skip", "forward_reward_weight", "ctrl_cost_weight",
        "reset_noise_scale"}},
      {"Ant-v4",
       "ant.xml",
       defaults(5, 1.0, 0.5, 1.0, {0.2, 1.0}, 0.1),
       {"xml_file", "frame_skip", "forward_reward_weight", "ctrl_cost_weight",
        "contact_cost_weight", "healthy_reward", "healthy_z_range", "reset_noise_scale",
        "terminate_when_unhealthy"}},
      {"Humanoid-v4",
       "humanoid.xml",
       defaults(5, 1.25, 0.1, 5.0, {1.0, 2.0}, 1e-2),
       {"xml_file", "frame_skip", "forward_reward_weight", "ctrl_cost_weight",
        "contact_cost_weight", "healthy_reward", "healthy_z_range", "reset_noise_scale",
        "terminate_when_unhealthy"}},
  };
  return t;
}

const Task& task(const std::string& id) {
  for (const auto& t : tasks())
    if (id == t.id) return t;
  throw Error("'" + id + "' is not a MuJoCo locomotion task");
}

bool takes(const Task& t, const std::string& key) {
  for (const auto& k : t.keys)
    if (k == key) return true;
  return false;
}

std::string joined(const std::vector<std::string>& items) {
  std::string out;
  for (const auto& item : items) out += (out.empty() ? "" : ", ") + item;
  return out;
}

}  // namespace

LocomotionOptions default_locomotion_options(const std::string& id) {
  return task(id).defaults;
}

LocomotionOptions parse_locomotion_options(const std::string& id, const EnvArgs& args) {
  const Task& t = task(id);
  Options o = t.defaults;
  for (const auto& [key, text] : args) {
    if (!takes(t, key))
      throw Error(id + ": unknown option '" + key + "' (accepted: " + joined(t.keys) + ")");
    field(key).set(Value{id, key, text}, o);
  }
  return o;
}

std::string locomotion_options_help(const std::string& id) {
  const Task& t = task(id);
  std::string out;
  for (const auto& key : t.keys) {
    const Field& f = field(key);
    const std::string value = key == "xml_file"
                                  ? std::string(t.model_file) + " in the model directory"
                                  : f.show(t.defaults);
    out += (out.empty() ? "" : "; ") + key + "=" + f.form + " (default " + value + ")";
  }
  return out;
}

std::string locomotion_model_file(const std::string& id) {
  return task(id).model_file;
}

}  // namespace posa::env
