// `posa envs [--json]`: every environment id with its sizes.

#include <cstdio>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "posa/env/registry.hpp"

namespace posa::cli {
namespace {

int run_envs(bool json) {
  nlohmann::json out = nlohmann::json::array();
  for (const auto& info : env::list_envs()) {
    const auto e = env::make_env(info.id);
    nlohmann::json row{{"id", info.id},
                       {"obs_dim", e->obs_dim()},
                       {"act_dim", e->act_dim()},
                       {"horizon", e->horizon()},
                       {"description", info.description}};
    if (!e->model_xml().empty()) row["model_xml"] = e->model_xml();
    if (auto p = e->true_partition()) row["true_partition"] = p->blocks();
    if (!info.options.empty()) row["options"] = info.options;
    out.push_back(row);
  }
  if (json) {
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
    if (row.contains("model_xml"))
      std::printf("%-20s %24s  model %s\n", "", "", row["model_xml"].get<std::string>().c_str());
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
  auto json = std::make_shared<bool>(false);
  CLI::App* sub = app.add_subcommand("envs", "List the environments with their sizes");
  sub->add_flag("--json", *json, "Print a JSON array");
  add_command(sub, [json] { return run_envs(*json); });
}

}  // namespace posa::cli
