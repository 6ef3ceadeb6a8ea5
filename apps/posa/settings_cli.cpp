#include "settings_cli.hpp"

#include "posa/core/error.hpp"

namespace posa::cli {

void add_run_settings(CLI::App* sub, algo::RunSpec& spec) {
  const algo::RunSpec defaults;
  for (const algo::Setting& s : algo::settings()) {
    std::string help(s.doc);
    if (!s.unit.empty()) help += " (" + std::string(s.unit) + ")";
    const auto parse = [&spec, &s](const CLI::results_t& values) {
      try {
        for (const auto& v : values) s.set(spec, v);
      } catch (const Error& e) {
        throw CLI::ValidationError(e.what());
      }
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

}  // namespace posa::cli
