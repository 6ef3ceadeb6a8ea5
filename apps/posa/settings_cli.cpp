#include "settings_cli.hpp"

#include "posa/algo/task.hpp"
#include "posa/core/error.hpp"

namespace posa::cli {

void add_run_settings(CLI::App* sub, algo::RunSpec& spec, std::set<std::string>* given) {
  const algo::RunSpec defaults;
  for (const algo::Setting& s : algo::settings()) {
    std::string help(s.doc);
    if (!s.unit.empty()) help += " (" + std::string(s.unit) + ")";
    const auto parse = [&spec, &s, given](const CLI::results_t& values) {
      try {
        for (const auto& v : values) s.set(spec, v);
      } catch (const Error& e) {
        throw CLI::ValidationError(e.what());
      }
      if (given != nullptr) given->insert(std::string(s.name));
      return true;
    };
    CLI::Option* opt = sub->add_option(s.flag(), parse, help);
    opt->type_name(std::string(s.type));
    const std::string def = s.text(defaults);
    if (!def.empty()) opt->default_str(def);
    opt->multi_option_policy(s.repeatable ? CLI::MultiOptionPolicy::TakeAll
                                          : CLI::MultiOptionPolicy::TakeLast);
  }
}

std::function<void(algo::RunSpec&)> resume_changes(const algo::RunSpec& spec,
                                                   const std::set<std::string>& given) {
  algo::RunSpec asked = spec;  // file arguments as a run records them
  asked.env_plugin = algo::absolute_paths(asked.env_plugin);
  asked.env_arg = algo::absolute_file_options(asked.env_arg);
  return [asked, given](algo::RunSpec& run) {
    std::string changeable;
    for (const algo::Setting& s : algo::settings())
      if (algo::may_change_on_resume(s.name)) {
        if (!changeable.empty()) changeable += ", ";
        changeable += s.flag();
      }
    for (const algo::Setting& s : algo::settings()) {
      if (given.count(std::string(s.name)) == 0) continue;
      const std::string value = s.text(asked);
      if (algo::may_change_on_resume(s.name)) {
        s.set(run, value);
      } else {
        POSA_REQUIRE(value == s.text(run),
                     s.flag() + " " + value + " differs from the run's config (" + s.text(run) +
                         "): a resumed run keeps its settings; only " + changeable + " may change");
      }
    }
  };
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
