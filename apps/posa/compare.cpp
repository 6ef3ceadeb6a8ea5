// `posa compare --env ID --estimators LIST --seeds LIST --steps N --out DIR`:
// every (estimator, seed) pair as its own `posa train` process, as many at
// once as there are cores, into DIR/<estimator>/seed<S>; runs already
// complete are skipped and interrupted ones resumed, so rerunning an
// interrupted compare continues it. Then DIR/summary.json, a table on the
// terminal and DIR/curves.png.

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <thread>

#include "commands.hpp"
#include "plot.hpp"
#include "posa/algo/saved_policy.hpp"
#include "posa/algo/spec.hpp"
#include "posa/algo/task.hpp"
#include "posa/analysis/runs.hpp"
#include "posa/core/error.hpp"
#include "posa/env/registry.hpp"
#include "posa/io/checkpoint.hpp"

namespace posa::cli {
namespace {

namespace fs = std::filesystem;

std::atomic<bool> g_stop{false};
extern "C" void on_compare_signal(int) {
  g_stop.store(true);
}

struct CompareOptions {
  std::string env;
  std::vector<std::string> env_args;
  std::vector<std::string> env_plugins;  // absolute paths
  std::vector<std::string> estimators{"ppo", "gadb", "adfb", "asdg"};
  std::vector<std::uint64_t> seeds{1, 2, 3};
  long steps = 0;
  std::string out;
  int jobs = 0;     // 0: one per core
  int threads = 1;  // per run
  std::string train_config;
  std::string metric = "episode_return_mean";  // of curves.png
};

// One arm of the comparison: a preset and optional posa train settings,
// written PRESET[:key=value]... (asdg:subspaces=2:critic-epochs=2).
struct Arm {
  std::string label;  // as given
  estimator::Preset preset = estimator::Preset::kPpo;
  std::vector<std::pair<const algo::Setting*, std::string>> settings;
  std::string dir_name;  // the label with ':' as '_' and '=' as '-'
};

// Settings posa compare sets for every run itself.
bool set_by_compare(std::string_view name) {
  for (const char* own : {"env", "env_arg", "env_plugin", "estimator", "seed", "steps", "threads"})
    if (name == own) return true;
  return false;
}

Arm parse_arm(const std::string& text) {
  Arm arm;
  arm.label = text;
  std::vector<std::string> parts;
  std::size_t start = 0;
  for (std::size_t i = 0; i <= text.size(); ++i)
    if (i == text.size() || text[i] == ':') {
      parts.push_back(text.substr(start, i - start));
      start = i + 1;
    }
  try {
    arm.preset = estimator::parse_preset(parts.front());
  } catch (const Error& e) {
    throw Error("--estimators: " + std::string(e.what()) + " in '" + text +
                "', each optionally followed by :key=value settings of posa train");
  }
  algo::RunSpec check;  // every value parses and lies in its range
  for (std::size_t i = 1; i < parts.size(); ++i) {
    const auto eq = parts[i].find('=');
    POSA_REQUIRE(eq != std::string::npos && eq > 0 && eq + 1 < parts[i].size(),
                 "--estimators: '" + parts[i] + "' in '" + text + "' is not key=value");
    const std::string key = parts[i].substr(0, eq), value = parts[i].substr(eq + 1);
    const algo::Setting* s = algo::find_setting(key);
    POSA_REQUIRE(s != nullptr, "--estimators: '" + key + "' in '" + text +
                                   "' is not a setting of posa train (see posa train --help)");
    POSA_REQUIRE(!set_by_compare(s->name),
                 "--estimators: '" + key + "' in '" + text + "' is set by posa compare itself");
    try {
      s->set(check, value);
    } catch (const Error& e) {
      throw Error("--estimators: " + std::string(e.what()) + " (in '" + text + "')");
    }
    arm.settings.emplace_back(s, value);
  }
  for (char c : text) arm.dir_name += c == ':' ? '_' : c == '=' ? '-' : c;
  POSA_REQUIRE(
      arm.dir_name.find('/') == std::string::npos && arm.dir_name != "." && arm.dir_name != "..",
      "--estimators: '" + text + "' cannot name a directory");
  return arm;
}

struct Pair {
  Arm arm;
  std::uint64_t seed;
  fs::path dir;
};

// The specification a pair's run is started with (before the preset and
// the task resolve what it leaves unset).
algo::RunSpec intended_spec(const Pair& p, const CompareOptions& opt) {
  algo::RunSpec spec;
  if (!opt.train_config.empty())
    for (const auto& f : read_settings_file(opt.train_config)) {
      try {
        algo::set_setting(spec, f.key, f.value);
      } catch (const Error& e) {
        throw Error(f.where + ": " + e.what());
      }
    }
  spec.env = opt.env;
  spec.env_arg = opt.env_args;
  spec.env_plugin = opt.env_plugins;
  spec.estimator = p.arm.preset;
  spec.seed = p.seed;
  spec.steps = opt.steps;
  for (const auto& [setting, value] : p.arm.settings) setting->set(spec, value);
  return spec;
}

// The settings in which a run's configuration differs from the intended
// one ("; its lr is 0.001, not 0.0003"), those that do not change what is
// computed (threads, checkpoint_every) and those the intended one leaves
// to the preset or the task aside.
std::string differences(const algo::RunSpec& run, const algo::RunSpec& intended) {
  std::string out;
  for (const auto& s : algo::settings()) {
    if (s.name == "threads" || s.name == "checkpoint_every" || !s.is_set(intended)) continue;
    if (s.text(run) != s.text(intended))
      out += "; its " + std::string(s.name) + " is " + s.text(run) + ", not " + s.text(intended);
  }
  return out;
}

enum class RunState { kComplete, kResumable, kFresh };

// Whether the run in p.dir is complete, can be resumed, or must start; an
// Error if the directory holds a run of something else.
RunState inspect(const Pair& p, const CompareOptions& opt) {
  if (!fs::exists(p.dir / "config.json")) return RunState::kFresh;
  std::ifstream in(p.dir / "config.json");
  // config.json is written atomically: one that does not read is not a
  // posa run of this version, and is not overwritten.
  const auto j = nlohmann::json::parse(in, nullptr, false);
  algo::RunSpec c;
  bool readable = !j.is_discarded();
  if (readable) {
    try {
      j.get_to(c);
    } catch (const std::exception&) {
      readable = false;
    }
  }
  POSA_REQUIRE(readable,
               (p.dir / "config.json").string() + " is not a posa run's config; use another --out");
  const std::string differs = differences(c, intended_spec(p, opt));
  POSA_REQUIRE(differs.empty(), p.dir.string() + " holds a run of " + c.env + " / " +
                                    estimator::preset_name(c.estimator) + " / seed " +
                                    std::to_string(c.seed) + " / " + std::to_string(c.steps) +
                                    " steps" + differs +
                                    ", not of this compare; use another --out");
  long rows = 0;
  if (fs::exists(p.dir / "progress.csv"))
    rows = static_cast<long>(analysis::read_progress(p.dir).rows());
  if (rows >= c.num_iterations()) return RunState::kComplete;
  if (!fs::exists(p.dir / "checkpoint.posa")) return RunState::kFresh;
  // Resumable only if the log holds every row up to the checkpoint (a log
  // that lost rows the checkpoint covers cannot be completed: start over).
  try {
    const long iteration = algo::read_policy(p.dir).iteration;
    return iteration <= rows ? RunState::kResumable : RunState::kFresh;
  } catch (const std::exception&) {
    return RunState::kFresh;
  }
}

std::vector<std::string> train_args(const Pair& p, const CompareOptions& opt, RunState state) {
  if (state == RunState::kResumable) return {"train", "--resume", p.dir.string(), "--quiet"};
  std::vector<std::string> a{"train",
                             "--env",
                             opt.env,
                             "--estimator",
                             estimator::preset_name(p.arm.preset),
                             "--seed",
                             std::to_string(p.seed),
                             "--steps",
                             std::to_string(opt.steps),
                             "--threads",
                             std::to_string(opt.threads),
                             "--out",
                             p.dir.string(),
                             "--overwrite",
                             "--quiet"};
  if (!opt.train_config.empty()) {
    a.emplace_back("--config");
    a.push_back(opt.train_config);
  }
  for (const auto& e : opt.env_args) {
    a.emplace_back("--env-arg");
    a.push_back(e);
  }
  for (const auto& plugin : opt.env_plugins) {
    a.emplace_back("--env-plugin");
    a.push_back(plugin);
  }
  for (const auto& [setting, value] : p.arm.settings) {
    a.push_back(setting->flag());
    a.push_back(value);
  }
  return a;
}

// Starts `posa train` with args, its output into log; returns the pid.
pid_t launch(const std::vector<std::string>& args, const fs::path& log) {
  fs::create_directories(log.parent_path());
  const pid_t pid = fork();
  POSA_REQUIRE(pid >= 0, "cannot start a training process (fork failed)");
  if (pid == 0) {
    const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    if (fd >= 0) {
      dup2(fd, STDOUT_FILENO);
      dup2(fd, STDERR_FILENO);
      close(fd);
    }
    std::vector<char*> argv;
    std::string self = "/proc/self/exe";
    argv.push_back(self.data());
    std::vector<std::string> copy = args;
    for (auto& s : copy) argv.push_back(s.data());
    argv.push_back(nullptr);
    execv("/proc/self/exe", argv.data());
    std::perror("posa compare: exec");
    _exit(127);
  }
  return pid;
}

// Where every run of the arm evaluated during training (eval.csv): the
// last evaluation's mean and the best one, over the seeds.
void add_eval_figures(const std::vector<Pair>& pairs, const std::string& name,
                      nlohmann::ordered_json& out) {
  std::vector<double> last, best;
  for (const auto& p : pairs) {
    if (p.arm.label != name) continue;
    if (!fs::exists(p.dir / "eval.csv")) return;
    const auto& means = analysis::read_progress(p.dir, "eval.csv").column("eval_return_mean");
    if (means.empty()) return;
    last.push_back(means.back());
    best.push_back(*std::max_element(means.begin(), means.end()));
  }
  const analysis::MeanInterval l = analysis::mean_ci95(last), b = analysis::mean_ci95(best);
  out["eval_last_mean"] = l.mean;
  out["eval_last_ci95"] = {l.lo, l.hi};
  out["eval_best_mean"] = b.mean;
  out["eval_best_ci95"] = {b.lo, b.hi};
  out["eval_last_per_seed"] = last;
  out["eval_best_per_seed"] = best;
}

nlohmann::ordered_json summarize(const CompareOptions& opt, const std::vector<Pair>& pairs,
                                 std::vector<std::string>& table) {
  nlohmann::ordered_json estimators = nlohmann::ordered_json::array();
  int width = 8;
  for (const auto& name : opt.estimators) width = std::max(width, static_cast<int>(name.size()));
  char line[512];
  std::snprintf(line, sizeof line, "%-*s %5s %30s %30s", width, "name", "seeds",
                "final return [95% CI]", "AUC return [95% CI]");
  table.emplace_back(line);
  for (const auto& name : opt.estimators) {
    std::vector<double> finals, aucs;
    std::vector<std::uint64_t> seeds;
    for (const auto& p : pairs) {
      if (p.arm.label != name) continue;
      const analysis::RunSummary s = analysis::summarize_run(analysis::read_progress(p.dir));
      finals.push_back(s.final_return);
      aucs.push_back(s.auc_return);
      seeds.push_back(p.seed);
    }
    const analysis::MeanInterval f = analysis::mean_ci95(finals);
    const analysis::MeanInterval a = analysis::mean_ci95(aucs);
    estimators.push_back({{"name", name},
                          {"seeds", seeds},
                          {"final_mean", f.mean},
                          {"final_ci95", {f.lo, f.hi}},
                          {"auc_mean", a.mean},
                          {"auc_ci95", {a.lo, a.hi}},
                          {"final_per_seed", finals},
                          {"auc_per_seed", aucs}});
    add_eval_figures(pairs, name, estimators.back());
    char fbuf[64], abuf[64];
    std::snprintf(fbuf, sizeof fbuf, "%.1f [%.1f, %.1f]", f.mean, f.lo, f.hi);
    std::snprintf(abuf, sizeof abuf, "%.1f [%.1f, %.1f]", a.mean, a.lo, a.hi);
    std::snprintf(line, sizeof line, "%-*s %5zu %30s %30s", width, name.c_str(), seeds.size(), fbuf,
                  abuf);
    table.emplace_back(line);
  }
  return {{"env", opt.env},
          {"steps", opt.steps},
          {"final_definition", "mean episode return over the last 10% of steps"},
          {"auc_definition", "mean episode return over the whole run"},
          {"estimators", estimators}};
}

int run_compare(const CompareOptions& opt) {
  {
    algo::RunSpec task;
    task.env = opt.env;
    task.env_arg = opt.env_args;
    task.env_plugin = opt.env_plugins;
    algo::make_task(task);  // a bad id, option or plugin fails before anything starts
  }
  POSA_REQUIRE(opt.steps > 0, "--steps must be positive");
  POSA_REQUIRE(!opt.estimators.empty() && !opt.seeds.empty(),
               "--estimators and --seeds need at least one value each");
  std::vector<Arm> arms;
  for (const auto& e : opt.estimators) {
    arms.push_back(parse_arm(e));
    for (std::size_t i = 0; i + 1 < arms.size(); ++i)
      POSA_REQUIRE(arms[i].dir_name != arms.back().dir_name,
                   "--estimators: '" + e + "' is listed twice");
  }
  if (!opt.train_config.empty())
    POSA_REQUIRE(fs::exists(opt.train_config),
                 "--train-config " + opt.train_config + ": no such file");
  const fs::path out = opt.out;
  fs::create_directories(out);

  std::vector<Pair> pairs;
  for (const auto& arm : arms)
    for (auto s : opt.seeds)
      pairs.push_back({arm, s, out / arm.dir_name / ("seed" + std::to_string(s))});
  std::vector<std::pair<Pair, RunState>> todo;
  int complete = 0;
  for (const auto& p : pairs) {
    const RunState st = inspect(p, opt);
    if (st == RunState::kComplete) {
      ++complete;
    } else {
      todo.emplace_back(p, st);
    }
  }
  const int cores = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  const int jobs = opt.jobs > 0 ? opt.jobs : std::max(1, cores / opt.threads);
  std::fprintf(stderr,
               "posa compare: %s, %zu runs (%d complete, %zu to run), %d at a time, %d thread%s "
               "each -> %s\n",
               opt.env.c_str(), pairs.size(), complete, todo.size(), jobs, opt.threads,
               opt.threads == 1 ? "" : "s", out.c_str());

  // Without SA_RESTART, so that a signal interrupts the wait below.
  struct sigaction action {};
  action.sa_handler = on_compare_signal;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
  std::map<pid_t, Pair> running;
  std::vector<std::string> failed;
  std::size_t next = 0;
  bool forwarded = false;
  while (next < todo.size() || !running.empty()) {
    while (!g_stop.load() && next < todo.size() && static_cast<int>(running.size()) < jobs) {
      const auto& [p, st] = todo[next++];
      const pid_t pid = launch(train_args(p, opt, st), p.dir / "train.log");
      running.emplace(pid, p);
      std::fprintf(stderr, "  started %s seed %llu%s\n", p.arm.label.c_str(),
                   static_cast<unsigned long long>(p.seed),
                   st == RunState::kResumable ? " (resuming)" : "");
    }
    if (g_stop.load() && !forwarded) {
      // The runs save their checkpoints and stop.
      for (const auto& [pid, p] : running) kill(pid, SIGINT);
      forwarded = true;
    }
    int status = 0;
    const pid_t pid = waitpid(-1, &status, 0);
    if (pid < 0) {
      if (errno == EINTR) continue;
      break;
    }
    const auto it = running.find(pid);
    if (it == running.end()) continue;
    const Pair p = it->second;
    running.erase(it);
    const bool ok = WIFEXITED(status) && WEXITSTATUS(status) == 0;
    if (ok) {
      std::fprintf(stderr, "  finished %s seed %llu\n", p.arm.label.c_str(),
                   static_cast<unsigned long long>(p.seed));
    } else if (!g_stop.load()) {
      failed.push_back(p.arm.label + " seed " + std::to_string(p.seed) + " (see " +
                       (p.dir / "train.log").string() + ")");
    }
  }
  if (g_stop.load()) {
    std::fprintf(stderr,
                 "interrupted: the runs saved their checkpoints; run the same command again to "
                 "continue\n");
    return 130;
  }
  if (!failed.empty()) {
    std::string list;
    for (const auto& f : failed) list += (list.empty() ? "" : "; ") + f;
    throw Error("compare: " + std::to_string(failed.size()) + " run(s) failed: " + list);
  }

  std::vector<std::string> table;
  const auto summary = summarize(opt, pairs, table);
  const std::string text = summary.dump(2) + "\n";
  io::write_file_atomic(out / "summary.json", {text.begin(), text.end()});
  std::printf("%s, %ld steps, %zu seeds\n", opt.env.c_str(), opt.steps, opt.seeds.size());
  for (const auto& l : table) std::printf("%s\n", l.c_str());
  std::vector<fs::path> runs;
  std::vector<std::string> labels;
  for (const auto& p : pairs) {
    runs.push_back(p.dir);
    labels.push_back(p.arm.label);
  }
  plot_runs(runs, out / "curves.png", opt.metric, opt.env, labels);
  std::printf("wrote %s and %s\n", (out / "summary.json").c_str(), (out / "curves.png").c_str());
  return 0;
}

}  // namespace

void register_compare(CLI::App& app) {
  auto opt = std::make_shared<CompareOptions>();
  CLI::App* sub = app.add_subcommand(
      "compare", "Train every (estimator, seed) pair and compare final and AUC returns");
  sub->add_option("--env", opt->env, "Environment id (see posa envs)")->required();
  sub->add_option("--env-arg", opt->env_args, "Task option key=value (repeatable)");
  sub->add_option("--env-plugin", opt->env_plugins,
                  "Shared library adding tasks (repeatable; see posa envs)");
  sub->add_option("--estimators", opt->estimators,
                  "Comma-separated presets, each optionally with posa train settings: "
                  "asdg:subspaces=2:critic-epochs=2")
      ->delimiter(',')
      ->capture_default_str();
  sub->add_option("--seeds", opt->seeds, "Comma-separated seeds")
      ->delimiter(',')
      ->capture_default_str();
  sub->add_option("--steps", opt->steps, "Environment steps per run")
      ->required()
      ->check(CLI::PositiveNumber);
  sub->add_option("--out", opt->out,
                  "Compare directory (runs in OUT/<estimator>/seed<S>, ':' as '_' and '=' as '-')")
      ->required();
  sub->add_option("--jobs", opt->jobs, "Runs at a time (default: cores / --threads)")
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--threads", opt->threads, "Threads per run")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  sub->add_option("--metric", opt->metric,
                  "column of curves.png: a progress.csv one, or eval_return_mean (runs with "
                  "--train-config eval_every)")
      ->capture_default_str();
  sub->add_option("--train-config", opt->train_config,
                  "A posa train --config file applied to every run");
  add_command(sub, [opt] {
    // As the runs record them (algo/task.hpp).
    opt->env_plugins = algo::absolute_paths(opt->env_plugins);
    opt->env_args = algo::absolute_file_options(opt->env_args);
    return run_compare(*opt);
  });
}

}  // namespace posa::cli
