#include "commands.hpp"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "posa/algo/spec.hpp"
#include "posa/core/error.hpp"

namespace posa::cli {
namespace {

std::map<const CLI::App*, Runner>& runners() {
  static std::map<const CLI::App*, Runner> table;
  return table;
}

}  // namespace

void add_command(CLI::App* sub, Runner run) {
  runners()[sub] = std::move(run);
}

int run_selected(const CLI::App& app) {
  for (const CLI::App* sub : app.get_subcommands()) {
    auto it = runners().find(sub);
    if (it != runners().end()) return it->second();
  }
  return 1;
}

namespace {

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

}  // namespace

std::vector<FileSetting> read_settings(std::istream& in, const std::string& name) {
  std::vector<FileSetting> out;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    const std::string where = name + ":" + std::to_string(number);
    line = trim(line.substr(0, line.find('#')));
    if (line.empty() || line.front() == '[') continue;
    const auto eq = line.find('=');
    POSA_REQUIRE(eq != std::string::npos && eq > 0,
                 where + ": expected key = value, got '" + line + "'");
    const std::string key = trim(line.substr(0, eq));
    std::string value = trim(line.substr(eq + 1));
    if (value.size() >= 2 && (value.front() == '"' || value.front() == '\'') &&
        value.back() == value.front())
      value = value.substr(1, value.size() - 2);
    if (value.size() >= 2 && value.front() == '[' && value.back() == ']')
      value = value.substr(1, value.size() - 2);
    const algo::Setting* setting = algo::find_setting(key);
    POSA_REQUIRE(setting != nullptr,
                 where + ": '" + key + "' is not a setting (see posa train --help)");
    // TOML forbids a key twice; taking the last would hide a mistake.
    for (const FileSetting& earlier : out)
      POSA_REQUIRE(algo::find_setting(earlier.key) != setting,
                   where + ": '" + key + "' is set a second time (first at " + earlier.where + ")");
    out.push_back({key, value, where});
  }
  return out;
}

std::vector<FileSetting> read_settings_file(const std::string& path) {
  std::error_code ec;
  POSA_REQUIRE(!std::filesystem::is_directory(path, ec),
               "--config: " + path + " is a directory, not a settings file");
  std::ifstream in(path);
  POSA_REQUIRE(static_cast<bool>(in), "--config: cannot open " + path);
  return read_settings(in, path);
}

void apply_settings_file(algo::RunSpec& spec, const std::string& path) {
  for (const auto& f : read_settings_file(path)) {
    try {
      algo::set_setting(spec, f.key, f.value);
    } catch (const Error& e) {
      throw Error(f.where + ": " + e.what());
    }
  }
}

namespace {

// The value of `--name VALUE` or `--name=VALUE` in args, or "" if absent.
std::string option_value(const std::vector<std::string>& args, const std::string& name) {
  for (size_t i = 0; i < args.size(); ++i) {
    if (args[i] == name && i + 1 < args.size()) return args[i + 1];
    if (args[i].rfind(name + "=", 0) == 0) return args[i].substr(name.size() + 1);
  }
  return "";
}

void append_flags(const std::vector<FileSetting>& file, std::vector<std::string>& settings) {
  for (const auto& s : file) {
    settings.push_back(algo::find_setting(s.key)->flag());
    settings.push_back(s.value);
  }
}

// `--tuned`: the tuned settings of the run's task (--env, default
// Hopper-v4), first of all settings.
void expand_tuned(std::vector<std::string>& args, std::vector<std::string>& settings) {
  const auto it = std::find(args.begin(), args.end(), "--tuned");
  if (it == args.end()) return;
  args.erase(it);
  POSA_REQUIRE(!args.empty() && args.front() == "train", "--tuned is an option of posa train");
  POSA_REQUIRE(option_value(args, "--resume").empty(),
               "--tuned applies to a new run: a resumed run keeps its own settings");
  std::string env = option_value(args, "--env");
  if (env.empty()) env = algo::RunSpec{}.env;
  const TunedSettings* tuned = find_tuned_settings(env);
  if (tuned == nullptr) {
    std::string known;
    for (const auto& t : tuned_settings()) known += (known.empty() ? "" : ", ") + t.env;
    throw Error("--tuned: no tuned settings for " + env +
                " (tuned: " + (known.empty() ? std::string("none") : known) + ")");
  }
  std::istringstream text(tuned->text);
  append_flags(read_settings(text, "configs/tuned/" + env + ".toml"), settings);
}

}  // namespace

const TunedSettings* find_tuned_settings(const std::string& env) {
  for (const auto& t : tuned_settings())
    if (t.env == env) return &t;
  return nullptr;
}

std::vector<std::string> expand_config_file(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  std::vector<std::string> settings;
  expand_tuned(args, settings);
  for (size_t i = 0; i < args.size(); ++i) {
    if (args[i] != "--config" && args[i].rfind("--config=", 0) != 0) continue;
    std::string path;
    size_t used = 1;
    if (args[i] == "--config") {
      POSA_REQUIRE(i + 1 < args.size(), "--config needs a file name");
      path = args[i + 1];
      used = 2;
    } else {
      path = args[i].substr(9);
    }
    append_flags(read_settings_file(path), settings);
    args.erase(args.begin() + static_cast<long>(i), args.begin() + static_cast<long>(i + used));
    --i;
  }
  if (!settings.empty() && !args.empty())
    args.insert(args.begin() + 1, settings.begin(), settings.end());
  return args;
}

}  // namespace posa::cli
