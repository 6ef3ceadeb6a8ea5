// `posa envs [--json]`: every environment id with its sizes.

#include <cstdio>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "posa/env/plugin.hpp"
#include "posa/env/registry.hpp"

namespace posa::cli {
namespace {

struct EnvsOptions {
  bool json = false;
  std::string env;  // one id (any family member, composite or option string)
  std::vector<std::string> plugins;
};

nlohmann::json describe(const std::string& id, const env::EnvInfo& info) {
  const auto e = env::make_env(id);
  nlohmann::json row{{"id", id},
                     {"obs_dim", e->obs_dim()},
                     {"act_dim", e->act_dim()},
                     {"horizon", e->horizon()},
                     {"description", info.description},
                     {"source", info.source}};
  if (!e->model_xml().empty()) row["model_xml"] = e->model_xml();
  if (auto p = e->true_partition()) row["true_partition"] = p->blocks();
  if (!info.options.empty()) row["options"] = info.options;
  return row;
}

int run_envs(const EnvsOptions& opt) {
  const bool json = opt.json;
  env::load_env_plugins(opt.plugins);
  nlohmann::json out = nlohmann::json::array();
  if (!opt.env.empty()) {
    const env::EnvInfo info = env::describe_env(opt.env);
    out.push_back(describe(opt.env, info));
  } else {
    for (const auto& info : env::list_envs()) out.push_back(describe(info.id, info));
  }
  if (json) {
    if (!opt.env.empty()) {
      std::printf("%s\n", out.front().dump(2).c_str());
      return 0;
    }
    std::printf("%s\n", out.dump(2).c_str());
    return 0;
  }
  std::printf("%-20s %7s %7s %8s  %s\n", "id", "obs", "act", "horizon", "description");
  for (const auto& row : out) {
    std::printf("%-20s %7d %7d %8d  %s\n", row["id"].get<std::string>().c_str(),
                row["obs_dim"].get<int>(), row["act_dim"].get<int>(), row["horizon"].get<int>(),
                row["description"].get<std::string>().c_str());
    if (row.contains("true_partition")) {
      std::string blocks;
      for (const auto& b : row["true_partition"]) {
        if (!blocks.empty()) blocks += '|';
        for (size_t i = 0; i < b.size(); ++i)
          blocks += (i ? "," : "") + std::to_string(b[i].get<int>());
      }
      std::printf("%-20s %24s  true partition %s\n", "", "", blocks.c_str());
    }
    if (row["source"] != "posa")
      std::printf("%-20s %24s  from %s\n", "", "", row["source"].get<std::string>().c_str());
    if (row.contains("model_xml"))
      std::printf("%-20s %24s  model %s\n", "", "", row["model_xml"].get<std::string>().c_str());
  }
  if (!opt.env.empty()) {
    if (out.front().contains("options"))
      std::printf("\nOptions: %s\n", out.front()["options"].get<std::string>().c_str());
    return 0;
  }
  // Each family's options once (its members share them).
  std::string shown;
  for (const auto& info : env::list_envs()) {
    if (info.options.empty() || shown.find(info.options) != std::string::npos) continue;
    shown += info.options;
    std::printf("\nOptions of %s (in the id after ':' or as --env-arg key=value): %s\n",
                info.description.c_str(), info.options.c_str());
  }
  std::printf("Composites: <N>x-<id> for any id above, e.g. 3x-Ant-v4.\n");
  return 0;
}

}  // namespace

void register_envs(CLI::App& app) {
  auto opt = std::make_shared<EnvsOptions>();
  CLI::App* sub = app.add_subcommand("envs", "List the environments with their sizes");
  sub->add_flag("--json", opt->json, "Print JSON (an array; one object with --env)");
  sub->add_option("--env", opt->env,
                  "Describe this id only: any member of a family (Quadratic-m30-k5), a "
                  "composite (3x-Ant-v4), with options (Quadratic-m6-k2:state=zero)");
  sub->add_option("--env-plugin", opt->plugins, "Shared library adding tasks (repeatable)");
  add_command(sub, [opt] { return run_envs(*opt); });
}

}  // namespace posa::cli
