#include "settings_cli.hpp"

#include "posa/algo/task.hpp"
#include "posa/core/error.hpp"

namespace posa::cli {

void add_run_settings(CLI::App* sub, algo::RunSpec& spec, std::set<std::string>* given) {
  const algo::RunSpec defaults;
  for (const algo::Setting& s : algo::settings()) {
    std::string help(s.doc);
    if (!s.unit.empty()) help += " (" + std::string(s.unit) + ")";
    // A true/false setting given bare (--tensorboard) means true, as the
    // command's other flags (--quiet, --deterministic) do.
    const bool boolean = s.type == "true|false";
    const auto parse = [&spec, &s, given, boolean](const CLI::results_t& values) {
      try {
        if (boolean && values.empty()) s.set(spec, "true");
        for (const auto& v : values) s.set(spec, boolean && v.empty() ? "true" : v);
      } catch (const Error& e) {
        throw CLI::ValidationError(e.what());
      }
      if (given != nullptr) given->insert(std::string(s.name));
      return true;
    };
    CLI::Option* opt = sub->add_option(s.flag(), parse, help);
    opt->type_name(std::string(s.type));
    // expected(0) first marks the option flag-like, so that a bare use
    // gives "true" rather than the default's text; expected(0, 1) then
    // lets it take a value.
    if (boolean) opt->expected(0)->expected(0, 1);
    const std::string def = s.text(defaults);
    if (!def.empty()) opt->default_str(def);
    opt->multi_option_policy(s.repeatable ? CLI::MultiOptionPolicy::TakeAll
                                          : CLI::MultiOptionPolicy::TakeLast);
  }
}

std::string threads_warning(const algo::RunSpec& spec, unsigned cores) {
  const std::string threads = "--threads " + std::to_string(spec.threads);
  if (cores > 0 && static_cast<unsigned>(spec.threads) > cores)
    return "posa train: warning: " + threads + " is more than the " + std::to_string(cores) +
           " cores of this machine: the threads wait for each other and training is slower, "
           "not faster (measured on 2 cores: 8 threads took 11x as long as 1)";
  if (spec.threads > spec.envs)
    return "posa train: warning: " + threads + " is more than --envs " + std::to_string(spec.envs) +
           ": the extra threads have no environment to step and slow training down (measured "
           "with 1 environment: 4 threads took 16x as long as 1)";
  return "";
}

}  // namespace posa::cli
