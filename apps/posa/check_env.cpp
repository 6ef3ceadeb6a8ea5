// `posa check-env ID`: the checks of posa/env/check.hpp on one task, each
// with its verdict; exits non-zero naming every failed check.

#include <cstdio>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "posa/core/error.hpp"
#include "posa/env/check.hpp"
#include "posa/env/plugin.hpp"

namespace posa::cli {
namespace {

struct CheckEnvOptions {
  std::string env;
  std::vector<std::string> env_args;
  std::vector<std::string> plugins;
  std::uint64_t seed = 1;
  bool json = false;
};

void print_report(const env::CheckReport& report) {
  std::printf("check-env %s\n", report.id.c_str());
  for (const auto& c : report.checks)
    std::printf("  %-4s  %-26s %s\n", env::verdict_name(c.verdict), c.name.c_str(),
                c.detail.c_str());
}

nlohmann::json report_json(const env::CheckReport& report) {
  nlohmann::json checks = nlohmann::json::array();
  for (const auto& c : report.checks)
    checks.push_back(
        {{"name", c.name}, {"verdict", env::verdict_name(c.verdict)}, {"detail", c.detail}});
  return {{"id", report.id}, {"passed", report.passed()}, {"checks", checks}};
}

int run_check_env(const CheckEnvOptions& opt) {
  env::load_env_plugins(opt.plugins);
  env::EnvArgs args;
  for (const auto& a : opt.env_args) env::parse_env_arg(a, args);
  env::CheckOptions options;
  options.seed = opt.seed;
  const env::CheckReport report = env::check_env(env::env_factory(opt.env, args), options);
  if (opt.json) {
    std::printf("%s\n", report_json(report).dump(2).c_str());
  } else {
    print_report(report);
  }
  std::fflush(stdout);
  if (report.passed()) return 0;
  std::string failed;
  for (const auto& name : report.failures()) {
    if (!failed.empty()) failed += ", ";
    failed += name;
  }
  throw Error(opt.env + " fails " + std::to_string(report.failures().size()) +
              " check(s): " + failed);
}

}  // namespace

void register_check_env(CLI::App& app) {
  auto opt = std::make_shared<CheckEnvOptions>();
  CLI::App* sub = app.add_subcommand(
      "check-env", "Check that a task keeps the environment contract before training it");
  sub->add_option("env", opt->env, "Environment id (with options after ':')")->required();
  sub->add_option("--env-arg", opt->env_args, "Task option key=value (repeatable)");
  sub->add_option("--env-plugin", opt->plugins, "Shared library adding tasks (repeatable)");
  sub->add_option("--seed", opt->seed, "Seed of the resets and actions");
  sub->add_flag("--json", opt->json, "Print the report as JSON");
  add_command(sub, [opt] { return run_check_env(*opt); });
}

}  // namespace posa::cli
