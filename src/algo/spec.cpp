// The settings table: parsing, checking and JSON of every setting of a run (spec.hpp).
#include "posa/algo/spec.hpp"

#include <charconv>
#include <cstdlib>
#include <limits>
#include <nlohmann/json.hpp>

#include "posa/core/error.hpp"
#include "posa/render/renderer.hpp"

namespace posa::algo {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// The range a number (or every number of a list) must lie in.
struct Check {
  double lo = -kInf, hi = kInf;
  bool lo_open = false, hi_open = false;

  [[nodiscard]] bool ok(double v) const {
    return (lo_open ? v > lo : v >= lo) && (hi_open ? v < hi : v <= hi);
  }
  [[nodiscard]] std::string describe() const {
    auto num = [](double v) {
      char buf[32];
      std::snprintf(buf, sizeof buf, "%g", v);
      return std::string(buf);
    };
    if (hi == kInf) {
      if (lo == 0 && lo_open) return "be positive";
      if (lo == 0) return "be non-negative";
      return "be at least " + num(lo);
    }
    return std::string("lie in ") + (lo_open ? "(" : "[") + num(lo) + ", " + num(hi) +
           (hi_open ? ")" : "]");
  }
};
Check any() {
  return {};
}
Check positive() {
  return {0, kInf, true, false};
}
Check non_negative() {
  return {0, kInf};
}
Check at_least(double x) {
  return {x, kInf};
}
Check range(double a, double b) {
  return {a, b};
}
Check open_range(double a, double b) {
  return {a, b, true, true};
}
Check range_below(double a, double b) {
  return {a, b, false, true};
}

[[noreturn]] void bad_value(std::string_view name, std::string_view text, const std::string& why) {
  throw Error(std::string(name) + ": '" + std::string(text) + "' " + why);
}

// An integer too large (or small) for its setting's type; the setting
// names its range (make_setting).
struct OutOfRange : Error {
  OutOfRange(std::string_view name, std::string_view text, std::string type_limits)
      : Error(std::string(name) + ": '" + std::string(text) + "' is out of range"),
        limits(std::move(type_limits)) {}
  std::string limits;  // "at most 2147483647"
};

std::string trim(std::string_view s) {
  const auto b = s.find_first_not_of(" \t");
  if (b == std::string_view::npos) return "";
  return std::string(s.substr(b, s.find_last_not_of(" \t") - b + 1));
}

std::vector<std::string> split_list(std::string_view text) {
  std::vector<std::string> items;
  std::size_t start = 0;
  for (std::size_t i = 0; i <= text.size(); ++i)
    if (i == text.size() || text[i] == ',') {
      const std::string item = trim(text.substr(start, i - start));
      if (!item.empty()) items.push_back(item);
      start = i + 1;
    }
  return items;
}

// Text and JSON of one type of setting.
template <class T>
struct Codec;

template <class E>
requires std::is_enum_v<E>
struct Codec<E> {
  static std::string type() { return choices_of(all_names(E{}), "|"); }
  static E parse(std::string_view name, std::string_view text) {
    for (const auto& v : all_names(E{}))
      if (text == v.name) return v.value;
    bad_value(name, text, "is not one of " + choices_of(all_names(E{}), ","));
  }
  static std::string format(E v) { return name_of(all_names(v), v); }
  static nlohmann::json json(E v) { return format(v); }
  static E from(std::string_view name, const nlohmann::json& j) {
    return parse(name, j.get<std::string>());
  }
};

template <class T>
requires std::is_integral_v<T> &&(!std::is_same_v<T, bool>)struct Codec<T> {
  static std::string type() { return "integer"; }
  static T parse(std::string_view name, std::string_view text) {
    T v{};
    if (std::is_unsigned_v<T> && text.starts_with('-') && text.size() > 1)
      throw OutOfRange(name, text, "at least 0");
    const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
    if (ec == std::errc::result_out_of_range)
      throw OutOfRange(name, text,
                       text.starts_with('-')
                           ? "at least " + std::to_string(std::numeric_limits<T>::min())
                           : "at most " + std::to_string(std::numeric_limits<T>::max()));
    if (ec != std::errc() || end != text.data() + text.size())
      bad_value(name, text, "is not an integer");
    return v;
  }
  static std::string format(T v) { return std::to_string(v); }
  static nlohmann::json json(T v) { return v; }
  static T from(std::string_view name, const nlohmann::json& j) {
    if (!j.is_number_integer()) bad_value(name, j.dump(), "is not an integer");
    if constexpr (std::is_unsigned_v<T>) {
      if (j.is_number_unsigned()) return j.get<T>();
      if (j.get<long long>() < 0) bad_value(name, j.dump(), "is negative");
      return static_cast<T>(j.get<long long>());
    } else {
      const long long v = j.get<long long>();
      if (v < std::numeric_limits<T>::min() || v > std::numeric_limits<T>::max())
        bad_value(name, j.dump(), "is out of range");
      return static_cast<T>(v);
    }
  }
};

template <>
struct Codec<double> {
  static std::string type() { return "number"; }
  static double parse(std::string_view name, std::string_view text) {
    const std::string s(text);
    char* end = nullptr;
    const double v = std::strtod(s.c_str(), &end);
    if (s.empty() || end != s.c_str() + s.size()) bad_value(name, text, "is not a number");
    if (!std::isfinite(v)) bad_value(name, text, "is not finite");
    return v;
  }
  // The shortest text that reads back as exactly v.
  static std::string format(double v) {
    char buf[32];
    for (int digits = 6; digits <= 17; ++digits) {
      std::snprintf(buf, sizeof buf, "%.*g", digits, v);
      if (std::strtod(buf, nullptr) == v) break;
    }
    return buf;
  }
  static nlohmann::json json(double v) { return v; }
  static double from(std::string_view name, const nlohmann::json& j) {
    if (!j.is_number()) bad_value(name, j.dump(), "is not a number");
    return j.get<double>();
  }
};

template <>
struct Codec<bool> {
  static std::string type() { return "true|false"; }
  static bool parse(std::string_view name, std::string_view text) {
    if (text == "true" || text == "1" || text == "yes" || text == "on") return true;
    if (text == "false" || text == "0" || text == "no" || text == "off") return false;
    bad_value(name, text, "is not true or false");
  }
  static std::string format(bool v) { return v ? "true" : "false"; }
  static nlohmann::json json(bool v) { return v; }
  static bool from(std::string_view name, const nlohmann::json& j) {
    if (!j.is_boolean()) bad_value(name, j.dump(), "is not true or false");
    return j.get<bool>();
  }
};

template <>
struct Codec<std::string> {
  static std::string type() { return "text"; }
  static std::string parse(std::string_view, std::string_view text) { return std::string(text); }
  static std::string format(const std::string& v) { return v; }
  static nlohmann::json json(const std::string& v) { return v; }
  static std::string from(std::string_view name, const nlohmann::json& j) {
    if (!j.is_string()) bad_value(name, j.dump(), "is not text");
    return j.get<std::string>();
  }
};

// Lists: comma-separated on a command line, arrays in JSON.
template <class E>
struct Codec<std::vector<E>> {
  static std::string type() { return "list of " + Codec<E>::type(); }
  static std::vector<E> parse(std::string_view name, std::string_view text) {
    std::vector<E> v;
    for (const auto& item : split_list(text)) v.push_back(Codec<E>::parse(name, item));
    return v;
  }
  static std::string format(const std::vector<E>& v) {
    std::string t;
    for (const auto& e : v) {
      if (!t.empty()) t += ',';
      t += Codec<E>::format(e);
    }
    return t;
  }
  static nlohmann::json json(const std::vector<E>& v) {
    nlohmann::json j = nlohmann::json::array();
    for (const auto& e : v) j.push_back(Codec<E>::json(e));
    return j;
  }
  static std::vector<E> from(std::string_view name, const nlohmann::json& j) {
    if (!j.is_array()) bad_value(name, j.dump(), "is not a list");
    std::vector<E> v;
    for (const auto& e : j) v.push_back(Codec<E>::from(name, e));
    return v;
  }
};

template <>
struct Codec<estimator::Subspaces> {
  static std::string type() { return "integer|auto|true"; }
  static estimator::Subspaces parse(std::string_view, std::string_view text) {
    return estimator::parse_subspaces(std::string(text));
  }
  static std::string format(const estimator::Subspaces& v) { return estimator::to_string(v); }
  static nlohmann::json json(const estimator::Subspaces& v) { return format(v); }
  static estimator::Subspaces from(std::string_view name, const nlohmann::json& j) {
    if (!j.is_string()) bad_value(name, j.dump(), "is not text");
    return parse(name, j.get<std::string>());
  }
};

// Unset: empty text, null in JSON.
template <class T>
struct Codec<std::optional<T>> {
  static std::string type() { return Codec<T>::type(); }
  static std::optional<T> parse(std::string_view name, std::string_view text) {
    if (text.empty()) return std::nullopt;
    return Codec<T>::parse(name, text);
  }
  static std::string format(const std::optional<T>& v) { return v ? Codec<T>::format(*v) : ""; }
  static nlohmann::json json(const std::optional<T>& v) {
    return v ? Codec<T>::json(*v) : nlohmann::json();
  }
  static std::optional<T> from(std::string_view name, const nlohmann::json& j) {
    if (j.is_null()) return std::nullopt;
    return Codec<T>::from(name, j);
  }
};

template <class T>
struct IsOptional : std::false_type {};
template <class T>
struct IsOptional<std::optional<T>> : std::true_type {};
template <class T>
struct IsNumberList : std::false_type {};
template <class E>
struct IsNumberList<std::vector<E>> : std::is_arithmetic<E> {};

// Checks a value against its range (every element of a list, a set optional).
template <class T>
void check_value(std::string_view name, const T& v, const Check& c) {
  if constexpr (std::is_arithmetic_v<T> && !std::is_same_v<T, bool>) {
    POSA_REQUIRE(c.ok(static_cast<double>(v)),
                 std::string(name) + " must " + c.describe() + ", got " + Codec<T>::format(v));
  } else if constexpr (IsOptional<T>::value) {
    if (v) check_value(name, *v, c);
  } else if constexpr (IsNumberList<T>::value) {
    for (const auto& e : v) check_value(name, e, c);
  }
}

template <class M>
struct MemberType;
template <class T>
struct MemberType<T RunSpec::*> {
  using type = T;
};

template <auto Field>
Setting make_setting(std::string_view name, std::string_view unit, Check check,
                     std::string_view doc) {
  using T = typename MemberType<decltype(Field)>::type;
  static const std::string type = Codec<T>::type();
  Setting s;
  s.name = name;
  s.type = type;
  s.unit = unit;
  s.doc = doc;
  s.repeatable = std::is_same_v<T, Strings>;
  s.text = [](const RunSpec& r) { return Codec<T>::format(r.*Field); };
  s.set = [name, check](RunSpec& r, std::string_view text) {
    T v{};
    try {
      v = Codec<T>::parse(name, text);
    } catch (const OutOfRange& e) {
      // The setting's own range if it bounds this side, else the type's.
      const bool large = e.limits.starts_with("at most");
      std::string rule = "be " + e.limits;
      if (large ? check.hi != kInf : check.lo != -kInf) {
        rule = check.describe();
      } else if (large && check.lo != -kInf) {
        rule = check.describe() + " and " + e.limits;
      }
      bad_value(name, text, "is out of range: it must " + rule);
    }
    check_value(name, v, check);
    if constexpr (std::is_same_v<T, Strings>) {
      (r.*Field).insert((r.*Field).end(), v.begin(), v.end());
    } else {
      r.*Field = std::move(v);
    }
  };
  s.to_json = [name](const RunSpec& r, nlohmann::json& j) {
    j[std::string(name)] = Codec<T>::json(r.*Field);
  };
  s.from_json = [name](RunSpec& r, const nlohmann::json& j) { r.*Field = Codec<T>::from(name, j); };
  s.is_set = [](const RunSpec& r) {
    if constexpr (IsOptional<T>::value) {
      return (r.*Field).has_value();
    } else {
      return true;
    }
  };
  s.check = [name, check](const RunSpec& r) { check_value(name, r.*Field, check); };
  return s;
}

std::vector<Setting> make_table() {
  std::vector<Setting> table;
#define POSA_SETTING_ENTRY(name, type, default_value, unit, check, doc) \
  table.push_back(make_setting<&RunSpec::name>(#name, unit, check, doc));
  POSA_RUN_SETTINGS(POSA_SETTING_ENTRY)
#undef POSA_SETTING_ENTRY
  return table;
}

std::string dashed(std::string_view name) {
  std::string s(name);
  for (char& c : s)
    if (c == '_') c = '-';
  return s;
}

}  // namespace

std::string Setting::flag() const {
  return "--" + dashed(name);
}

const std::vector<Setting>& settings() {
  static const std::vector<Setting> table = make_table();
  return table;
}

const Setting* find_setting(std::string_view name) {
  std::string key(name);
  for (char& c : key)
    if (c == '-') c = '_';
  for (const auto& s : settings())
    if (s.name == key) return &s;
  return nullptr;
}

void set_setting(RunSpec& spec, std::string_view name, std::string_view text) {
  const Setting* s = find_setting(name);
  POSA_REQUIRE(s != nullptr, "unknown setting '" + std::string(name) + "'");
  s->set(spec, text);
}

bool may_change_on_resume(std::string_view name) {
  return name == "steps" || name == "threads" || name == "checkpoint_every" ||
         name == "checkpoint_seconds" || name == "snapshot_every";
}

long RunSpec::num_iterations() const {
  const long per = global_batch_size();
  return steps / per + (steps % per != 0 ? 1 : 0);
}

void RunSpec::validate() const {
  for (const auto& s : settings()) s.check(*this);
  POSA_REQUIRE(ranks >= 1, "the number of ranks must be at least 1");
  POSA_REQUIRE(!critic_shrink_blocks || critic_shrink,
               "critic_shrink_blocks needs critic_shrink (one c per block is a kind of shrink)");
  POSA_REQUIRE(lr_min <= lr_max, "lr_min (" + Codec<double>::format(lr_min) +
                                     ") must be at most lr_max (" + Codec<double>::format(lr_max) +
                                     ")");
  POSA_REQUIRE(!kl_target || !anneal_lr,
               "kl_target and anneal_lr are two schedules of the learning rate: set anneal_lr "
               "false to use kl_target");
  POSA_REQUIRE(!kl_target || (learning_rate >= lr_min && learning_rate <= lr_max),
               "with kl_target, learning_rate (" + Codec<double>::format(learning_rate) +
                   ") must lie in [lr_min, lr_max] = [" + Codec<double>::format(lr_min) + ", " +
                   Codec<double>::format(lr_max) + "]");
  POSA_REQUIRE(!stop_at_return || eval_every > 0,
               "stop_at_return needs evaluations: set eval_every");
  POSA_REQUIRE(eval_every == 0 || ranks == 1,
               "evaluation during training (eval_every) runs in one process only");
  POSA_REQUIRE(!kl_stop || ranks == 1,
               "kl_stop runs in one process only (each rank's minibatch has its own KL)");
  POSA_REQUIRE(video_every == 0 || ranks == 1,
               "recording during training (video_every) runs in one process only");
  {
    render::RenderSettings size;
    render::parse_size(video_size, size, "video_size");
  }
  const std::string envs_text = ranks == 1 ? "envs (" + std::to_string(envs) + ")"
                                           : "envs times the ranks (" + std::to_string(envs) +
                                                 " x " + std::to_string(ranks) + ")";
  POSA_REQUIRE(static_cast<long>(steps_per_iteration) >= static_cast<long>(envs) * ranks,
               "steps_per_iteration (" + std::to_string(steps_per_iteration) +
                   ") must be at least " + envs_text);
  // The step count after the last iteration (rounded up to whole
  // iterations) must fit its type too.
  const long most_steps = std::numeric_limits<long>::max() - global_batch_size();
  POSA_REQUIRE(steps <= most_steps, "steps (" + std::to_string(steps) + ") must be at most " +
                                        std::to_string(most_steps) +
                                        " with this steps_per_iteration, so that the step count "
                                        "after the last iteration fits in 64 bits");
  POSA_REQUIRE(minibatches <= batch_size(), "minibatches (" + std::to_string(minibatches) +
                                                ") must be at most the batch of each process (" +
                                                std::to_string(batch_size()) + ")");
  POSA_REQUIRE(critic_minibatches <= batch_size(),
               "critic_minibatches (" + std::to_string(critic_minibatches) +
                   ") must be at most the batch of each process (" + std::to_string(batch_size()) +
                   ")");
  POSA_REQUIRE(critic_holdout == 0 || (critic_holdout_size() >= 1 &&
                                       batch_size() - critic_holdout_size() >= critic_minibatches),
               "critic_holdout " + Codec<double>::format(critic_holdout) +
                   " leaves no held-out sample or too few samples for critic_minibatches in a "
                   "batch of " +
                   std::to_string(batch_size()));
}

void to_json(nlohmann::json& j, const RunSpec& spec) {
  j = nlohmann::json::object();
  for (const auto& s : settings()) s.to_json(spec, j);
  j["ranks"] = spec.ranks;
  j["format"] = kRunSpecFormat;
}

namespace {

// A configuration of format 1 (posa before the settings table) in the
// names and conventions of format 2.
nlohmann::json upgraded(const nlohmann::json& old) {
  nlohmann::json j;
  for (auto it = old.begin(); it != old.end(); ++it) {
    std::string key = it.key();
    if (key == "total_steps") key = "steps";
    if (key == "num_envs") key = "envs";
    if (key == "env_args") key = "env_arg";
    nlohmann::json value = it.value();
    // "" was the preset's choice, a negative gamma the task's.
    if ((key == "subspaces" || key == "baseline" || key == "covariance") && value == "")
      value = nullptr;
    if (key == "gamma" && value.is_number() && value.get<double>() < 0) value = nullptr;
    j[key] = value;
  }
  // Runs written before the held-out set and the shrunk baselines existed
  // had neither.
  if (!j.contains("critic_holdout")) j["critic_holdout"] = 0.0;
  if (!j.contains("critic_shrink")) j["critic_shrink"] = false;
  if (!j.contains("partition_tau")) j["partition_tau"] = partition::LearnerConfig{}.tau;
  return j;
}

}  // namespace

void from_json(const nlohmann::json& in, RunSpec& spec) {
  POSA_REQUIRE(in.is_object(), "a run configuration must be a JSON object");
  const int format =
      in.contains("format") && in["format"].is_number_integer() ? in["format"].get<int>() : 1;
  POSA_REQUIRE(format >= 1 && format <= kRunSpecFormat,
               "run configuration format " + std::to_string(format) +
                   " is newer than this posa reads (" + std::to_string(kRunSpecFormat) + ")");
  nlohmann::json j = format == 1 ? upgraded(in) : in;
  // Runs written before the critic could see actions in policy units saw
  // them raw.
  if (!j.contains("critic_action_units")) j["critic_action_units"] = "raw";
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string& key = it.key();
    if (key == "version" || key == "format") continue;
    if (key == "ranks") {
      POSA_REQUIRE(it.value().is_number_integer(), "configuration key 'ranks' is not an integer");
      spec.ranks = it.value().get<int>();
      continue;
    }
    const Setting* s = find_setting(key);
    POSA_REQUIRE(s != nullptr && s->name == key, "unknown configuration key '" + key + "'");
    try {
      s->from_json(spec, it.value());
    } catch (const nlohmann::json::exception&) {
      throw Error("configuration key '" + key + "' has a value of the wrong type");
    }
  }
}

}  // namespace posa::algo
