#include "posa/env/registry.hpp"

#include <algorithm>
#include <mutex>
#include <optional>
#include <regex>
#include <sstream>
#include <utility>

#include "posa/core/error.hpp"
#include "posa/env/composite.hpp"
#include "posa/env/mujoco/locomotion.hpp"
#include "posa/env/point_mass.hpp"
#include "posa/env/quadratic.hpp"
#include "registration_source.hpp"

namespace posa::env {
namespace {

constexpr int kMaxCopies = 64;

// "<N>x-<id>": the copies N and the id copied.
const std::regex& composite_pattern() {
  static const std::regex pattern(R"(^([0-9]+)x-(.+)$)");
  return pattern;
}

std::string known_ids_text();

// Splits "base:key=value,key=value" into base and args.
std::string split_options(const std::string& id, EnvArgs& args) {
  const auto colon = id.find(':');
  if (colon == std::string::npos) return id;
  std::stringstream in(id.substr(colon + 1));
  std::string item;
  while (std::getline(in, item, ',')) {
    if (!item.empty()) parse_env_arg(item, args);
  }
  return id.substr(0, colon);
}

}  // namespace

void parse_env_arg(const std::string& text, EnvArgs& args) {
  const auto eq = text.find('=');
  POSA_REQUIRE(eq != std::string::npos && eq > 0,
               "environment option '" + text + "' must have the form key=value");
  args[text.substr(0, eq)] = text.substr(eq + 1);
}

namespace {

std::unique_ptr<Env> make_composite(const std::string& id, const EnvArgs& args);

std::vector<EnvFamily> builtin_families() {
  std::vector<EnvFamily> out;
  for (const auto& id : locomotion_ids())
    out.push_back({id,
                   "MuJoCo locomotion (Gymnasium v4 semantics, v5 options)",
                   locomotion_options_help(id),
                   {id},
                   nullptr,
                   [](const std::string& name, const EnvArgs& args) -> std::unique_ptr<Env> {
                     return make_locomotion(name, args);
                   }});
  out.push_back({"<N>x-<id>",
                 "composite: copies side by side, one action block per copy",
                 "independent=false: true resets each copy that terminates on its own and runs "
                 "the composite to its horizon (other options go to the copies)",
                 {"2x-Hopper-v4", "3x-Hopper-v4", "2x-Walker2d-v4", "2x-Ant-v4",
                  "2x-Hopper-v4:independent=true"},
                 [](const std::string& id) { return std::regex_match(id, composite_pattern()); },
                 make_composite});
  out.push_back({"Quadratic-m<M>-k<K>",
                 "synthetic quadratic task with K hidden action blocks",
                 quadratic_options_help(),
                 {"Quadratic-m4-k2", "Quadratic-m6-k2", "Quadratic-m10-k2", "Quadratic-m20-k4",
                  "Quadratic-m40-k8"},
                 [](const std::string& id) { return id.rfind("Quadratic-", 0) == 0; },
                 [](const std::string& id, const EnvArgs& args) -> std::unique_ptr<Env> {
                   return std::make_unique<QuadraticEnv>(parse_quadratic(id, args));
                 }});
  out.push_back({"PointMass-n<N>",
                 "many-agent point mass: N planar agents, each with its own goal and exit",
                 point_mass_options_help(),
                 {"PointMass-n1", "PointMass-n5", "PointMass-n20", "PointMass-n100"},
                 [](const std::string& id) { return id.rfind("PointMass-", 0) == 0; },
                 [](const std::string& id, const EnvArgs& args) -> std::unique_ptr<Env> {
                   return std::make_unique<PointMassEnv>(parse_point_mass(id, args));
                 }});
  return out;
}

// A family and what registered it (EnvInfo::source).
struct Registered : EnvFamily {
  std::string source;
};

std::vector<Registered> posa_families() {
  std::vector<Registered> out;
  for (auto& f : builtin_families()) out.push_back({std::move(f), "posa"});
  return out;
}

struct Registry {
  std::mutex mutex;
  std::vector<Registered> families = posa_families();
};

Registry& registry() {
  static Registry r;
  return r;
}

bool family_matches(const EnvFamily& f, const std::string& id) {
  return f.matches ? f.matches(id) : id == f.name;
}

// The family that makes `id`, copied out of the lock; null if none.
std::optional<Registered> find_family(const std::string& id) {
  Registry& r = registry();
  const std::lock_guard lock(r.mutex);
  for (const auto& f : r.families)
    if (family_matches(f, id)) return f;
  return std::nullopt;
}

// The copies of the innermost task that a (possibly nested) composite id
// holds: 4x-8x-Hopper-v4 holds 32. Each count is read from at most three
// digits, so the product cannot overflow before it is compared.
long nested_copies(const std::string& id) {
  std::smatch match;
  if (!std::regex_match(id, match, composite_pattern())) return 1;
  return std::stol(match[1].str().substr(0, 3)) * std::min(nested_copies(match[2].str()), 1000L);
}

std::unique_ptr<Env> make_composite(const std::string& id, const EnvArgs& args) {
  std::smatch match;
  std::regex_match(id, match, composite_pattern());
  const int n = std::stoi(match[1].str().substr(0, 3));
  POSA_REQUIRE(
      n >= 1 && n <= kMaxCopies,
      "composite '" + id + "': the number of copies must be 1.." + std::to_string(kMaxCopies));
  // Nested composites multiply: the bound is on the copies of the task
  // inside, so that 64x-64x-Hopper-v4 (4,096 Hoppers) is refused too.
  const long total = nested_copies(id);
  POSA_REQUIRE(total <= kMaxCopies, "composite '" + id + "' holds " + std::to_string(total) +
                                        " copies of its task in all; nested composites multiply, "
                                        "and at most " +
                                        std::to_string(kMaxCopies) + " copies are allowed");
  // `independent` is the composite's; every other option goes to the copies.
  EnvArgs copy_args = args;
  bool independent = false;
  if (const auto it = copy_args.find("independent"); it != copy_args.end()) {
    POSA_REQUIRE(it->second == "true" || it->second == "false",
                 "composite '" + id + "': option independent must be true or false, got '" +
                     it->second + "'");
    independent = it->second == "true";
    copy_args.erase(it);
  }
  std::vector<std::unique_ptr<Env>> copies;
  for (int i = 0; i < n; ++i) copies.push_back(make_env(match[2].str(), copy_args));
  return std::make_unique<CompositeEnv>(std::move(copies), independent);
}

}  // namespace

void register_env(EnvFamily family) {
  POSA_REQUIRE(!family.name.empty(), "an environment family needs a name");
  POSA_REQUIRE(family.make != nullptr, "environment " + family.name + " has no make function");
  if (family.members.empty() && !family.matches) family.members.push_back(family.name);
  Registry& r = registry();
  const std::lock_guard lock(r.mutex);
  std::vector<std::string> ids = family.members;
  if (!family.matches) ids.push_back(family.name);
  for (const auto& id : ids)
    for (const auto& f : r.families)
      POSA_REQUIRE(!family_matches(f, id) && f.name != id,
                   "environment '" + id + "' is already registered (" + f.name + ")");
  r.families.push_back({std::move(family), detail::registration_source()});
}

void register_env(const std::string& id, const std::string& description,
                  std::function<std::unique_ptr<Env>(const EnvArgs& args)> make,
                  const std::string& options) {
  POSA_REQUIRE(make != nullptr, "environment " + id + " has no make function");
  POSA_REQUIRE(id.find(':') == std::string::npos && id.find(',') == std::string::npos,
               "environment id '" + id + "' may not hold ':' or ','");
  EnvFamily family;
  family.name = id;
  family.description = description;
  family.options = options;
  family.members = {id};
  family.make = [make](const std::string&, const EnvArgs& args) { return make(args); };
  register_env(std::move(family));
}

bool is_registered(const std::string& full_id) {
  EnvArgs ignored;
  return find_family(split_options(full_id, ignored)).has_value();
}

EnvInfo describe_env(const std::string& full_id) {
  EnvArgs ignored;
  const std::string id = split_options(full_id, ignored);
  const std::optional<Registered> family = find_family(id);
  if (!family) throw Error("unknown environment '" + id + "'; known: " + known_ids_text());
  return {id, family->description, family->options, family->source};
}

std::vector<EnvInfo> list_envs() {
  Registry& r = registry();
  const std::lock_guard lock(r.mutex);
  std::vector<EnvInfo> out;
  for (const auto& f : r.families)
    for (const auto& id : f.members) out.push_back({id, f.description, f.options, f.source});
  return out;
}

std::unique_ptr<Env> make_env(const std::string& full_id, const EnvArgs& extra) {
  EnvArgs args;
  const std::string id = split_options(full_id, args);
  for (const auto& [k, v] : extra) args[k] = v;
  const std::optional<Registered> family = find_family(id);
  if (!family) throw Error("unknown environment '" + id + "'; known: " + known_ids_text());
  auto env = family->make(id, args);
  POSA_REQUIRE(env != nullptr, "environment " + id + ": its make function returned nothing");
  return env;
}

namespace {

std::string known_ids_text() {
  std::string ids, families;
  Registry& r = registry();
  const std::lock_guard lock(r.mutex);
  for (const auto& f : r.families) {
    if (f.matches) {
      if (!families.empty()) families += ", ";
      families += f.name;
    }
    for (const auto& id : f.members) {
      if (!ids.empty()) ids += ", ";
      ids += id;
    }
  }
  return ids + (families.empty() ? "" : " (families: " + families + ")");
}

}  // namespace

namespace detail {
namespace {
thread_local std::string current_source = "program";
}  // namespace

RegistrationSource::RegistrationSource(std::string source)
    : previous_(std::exchange(current_source, std::move(source))) {}

RegistrationSource::~RegistrationSource() {
  current_source = std::move(previous_);
}

const std::string& registration_source() {
  return current_source;
}

}  // namespace detail

EnvFactory env_factory(const std::string& id, const EnvArgs& args) {
  make_env(id, args);  // fail now, with the message, not inside a worker
  return [id, args] { return make_env(id, args); };
}

}  // namespace posa::env
