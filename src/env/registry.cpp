#include "posa/env/registry.hpp"

#include <regex>
#include <sstream>

#include "posa/core/error.hpp"
#include "posa/env/composite.hpp"
#include "posa/env/mujoco/locomotion.hpp"
#include "posa/env/quadratic.hpp"

namespace posa::env {
namespace {

constexpr int kMaxCopies = 64;

std::string known_ids_text() {
  std::string out;
  for (const auto& info : list_envs()) out += (out.empty() ? "" : ", ") + info.id;
  return out + " (families: Quadratic-m<M>-k<K>, <N>x-<id>)";
}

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

std::vector<EnvInfo> list_envs() {
  std::vector<EnvInfo> out;
  for (const auto& id : locomotion_ids())
    out.push_back({id, "MuJoCo locomotion (Gymnasium v4 semantics)", ""});
  for (const char* id : {"2x-Hopper-v4", "3x-Hopper-v4", "2x-Walker2d-v4", "2x-Ant-v4"})
    out.push_back(
        {id, "composite: independent copies side by side, one action block per copy", ""});
  for (const char* id : {"Quadratic-m4-k2", "Quadratic-m6-k2", "Quadratic-m10-k2",
                         "Quadratic-m20-k4", "Quadratic-m40-k8"})
    out.push_back(
        {id, "synthetic quadratic task with K hidden action blocks", quadratic_options_help()});
  return out;
}

std::unique_ptr<Env> make_env(const std::string& full_id, const EnvArgs& extra) {
  EnvArgs args;
  const std::string id = split_options(full_id, args);
  for (const auto& [k, v] : extra) args[k] = v;

  static const std::regex composite(R"(^([0-9]+)x-(.+)$)");
  std::smatch match;
  if (std::regex_match(id, match, composite)) {
    const int n = std::stoi(match[1].str().substr(0, 3));
    POSA_REQUIRE(
        n >= 1 && n <= kMaxCopies,
        "composite '" + id + "': the number of copies must be 1.." + std::to_string(kMaxCopies));
    std::vector<std::unique_ptr<Env>> copies;
    for (int i = 0; i < n; ++i) copies.push_back(make_env(match[2].str(), args));
    return std::make_unique<CompositeEnv>(std::move(copies));
  }
  if (id.rfind("Quadratic-", 0) == 0)
    return std::make_unique<QuadraticEnv>(parse_quadratic(id, args));
  if (auto env = make_locomotion(id)) {
    if (!args.empty()) throw Error(id + " takes no options (got '" + args.begin()->first + "')");
    return env;
  }
  throw Error("unknown environment '" + id + "'; known: " + known_ids_text());
}

EnvFactory env_factory(const std::string& id, const EnvArgs& args) {
  make_env(id, args);  // fail now, with the message, not inside a worker
  return [id, args] { return make_env(id, args); };
}

}  // namespace posa::env
