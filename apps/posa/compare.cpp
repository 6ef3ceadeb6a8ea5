// `posa compare --env ID --estimators LIST --seeds LIST --steps N --out DIR`:
// every (estimator, seed) pair as its own `posa train` process, as many at
// once as there are cores, into DIR/<estimator>/seed<S>; runs already
// complete are skipped and interrupted ones resumed, so rerunning an
// interrupted compare continues it. Then DIR/summary.json, a table on the
// terminal and DIR/curves.png.

#include <fcntl.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <thread>

#include "commands.hpp"
#include "plot.hpp"
#include "posa/algo/run_dir.hpp"
#include "posa/algo/saved_policy.hpp"
#include "posa/algo/spec.hpp"
#include "posa/algo/task.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/algo/training_eval.hpp"
#include "posa/analysis/runs.hpp"
#include "posa/core/error.hpp"
#include "posa/env/registry.hpp"
#include "posa/io/checkpoint.hpp"
#include "posa/io/dir_lock.hpp"
#include "posa/io/progress_log.hpp"

namespace posa::cli {
namespace {

namespace fs = std::filesystem;

// SIGINT/SIGTERM received: the first asks the runs to stop after their
// iteration, the second to stop now (each forwarded to them).
std::atomic<int> g_signals{0};
extern "C" void on_compare_signal(int) {
  static const char ack[] =
      "\nposa compare: stopping the runs after their iteration; Ctrl-C again to stop them now\n";
  if (g_signals.fetch_add(1) == 0) {
    const ssize_t n = write(STDERR_FILENO, ack, sizeof ack - 1);
    (void)n;
  }
}
bool stopping() {
  return g_signals.load() > 0;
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
  if (!opt.train_config.empty()) apply_settings_file(spec, opt.train_config);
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
// computed (those that may change on resume, but for steps) and those the
// intended one leaves to the preset or the task aside.
std::string differences(const algo::RunSpec& run, const algo::RunSpec& intended) {
  std::string out;
  for (const auto& s : algo::settings()) {
    const bool keeps_meaning = s.name != "steps" && algo::may_change_on_resume(s.name);
    if (keeps_meaning || !s.is_set(intended)) continue;
    if (s.text(run) != s.text(intended))
      out += "; its " + std::string(s.name) + " is " + s.text(run) + ", not " + s.text(intended);
  }
  return out;
}

enum class RunState { kComplete, kResumable, kFresh };

// The run config.json in p.dir describes; an Error if it is not a posa
// run's, or is of another run than this compare's.
algo::RunSpec existing_spec(const Pair& p, const CompareOptions& opt) {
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
  return c;
}

// Whether the run in p.dir is complete, can be resumed, or must start
// (again); `why` says why a run there starts again. A run is resumed or
// counted complete only if its checkpoint reads and its logs hold every
// row up to the checkpoint (the checks of posa train --resume), so that
// the summary reads whole curves.
RunState inspect(const Pair& p, const CompareOptions& opt, std::string& why) {
  if (!fs::exists(p.dir / "config.json")) return RunState::kFresh;
  const algo::RunSpec c = existing_spec(p, opt);
  try {
    const long iteration = algo::read_policy(p.dir).iteration;
    algo::check_logs(p.dir, c, iteration);
    return iteration >= c.num_iterations() ? RunState::kComplete : RunState::kResumable;
  } catch (const std::exception& e) {
    why = e.what();
    return RunState::kFresh;
  }
}

std::vector<std::string> train_args(const Pair& p, const CompareOptions& opt, RunState state) {
  // A resumed run keeps its settings; its thread count is this compare's.
  if (state == RunState::kResumable)
    return {"train",  "--resume", p.dir.string(), "--threads", std::to_string(opt.threads),
            "--quiet"};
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
// The run is in a process group of its own, so that a Ctrl-C on the
// terminal reaches compare alone, which forwards it (once per Ctrl-C); and
// it gets SIGTERM (stop after the iteration, saved) when compare dies, so
// that no run outlives it, however it ends.
pid_t launch(const std::vector<std::string>& args, const fs::path& log) {
  fs::create_directories(log.parent_path());
  const pid_t parent = getpid();
  const pid_t pid = fork();
  POSA_REQUIRE(pid >= 0, "cannot start a training process (fork failed)");
  if (pid == 0) {
    setpgid(0, 0);
    // A parent that died before prctl took effect sends no signal: check.
    if (prctl(PR_SET_PDEATHSIG, SIGTERM) != 0 || getppid() != parent) _exit(1);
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

// Every arm's run, checked as posa train will check it (each setting,
// their combination, the task, the estimator on it, the memory it needs)
// before any run starts; two arms that are the same run are refused.
std::vector<Arm> checked_arms(const CompareOptions& opt) {
  std::vector<Arm> arms;
  std::vector<std::string> specs;
  for (const auto& e : opt.estimators) {
    const Arm& arm = arms.emplace_back(parse_arm(e));
    for (std::size_t i = 0; i + 1 < arms.size(); ++i)
      POSA_REQUIRE(arms[i].dir_name != arm.dir_name, "--estimators: '" + e + "' is listed twice");
    algo::RunSpec spec;
    try {
      spec = intended_spec({arm, opt.seeds.front(), {}}, opt);
      spec.threads = opt.threads;
      const algo::Trainer trainer(spec);
      specs.push_back(nlohmann::json(trainer.spec()).dump());
    } catch (const Error& err) {
      throw Error("--estimators '" + e + "': " + err.what());
    }
    for (std::size_t i = 0; i + 1 < arms.size(); ++i)
      POSA_REQUIRE(specs[i] != specs.back(), "--estimators: '" + arms[i].label + "' and '" + e +
                                                 "' are the same run (the same settings)");
  }
  return arms;
}

// Runs whose directories another process still writes: after a compare
// was killed its runs got SIGTERM and save after their iteration; a rerun
// waits for them (at most two minutes), then refuses, naming the writer.
void wait_for_writers(const std::vector<Pair>& pairs) {
  for (const auto& p : pairs) {
    std::string holder = io::DirectoryLock::holder(p.dir);
    if (holder.empty()) continue;
    std::fprintf(stderr, "  waiting for %s: it is being written by %s\n", p.dir.c_str(),
                 holder.c_str());
    for (int i = 0; i < 1200 && !holder.empty() && !stopping(); ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      holder = io::DirectoryLock::holder(p.dir);
    }
    POSA_REQUIRE(holder.empty() || stopping(),
                 p.dir.string() + " is still being written by " + holder +
                     " after two minutes: stop that process or wait for it, then run again");
  }
}

struct Outcome {
  std::vector<std::string> failed;
};

// Runs `todo`, `jobs` at a time; forwards each Ctrl-C (SIGINT, SIGTERM)
// to the runs, and starts no more after the first.
Outcome run_all(const std::vector<std::pair<Pair, RunState>>& todo, const CompareOptions& opt,
                int jobs) {
  std::map<pid_t, Pair> running;
  Outcome outcome;
  std::size_t next = 0;
  int forwarded = 0;
  while (next < todo.size() || !running.empty()) {
    while (!stopping() && next < todo.size() && static_cast<int>(running.size()) < jobs) {
      const auto& [p, st] = todo[next++];
      const pid_t pid = launch(train_args(p, opt, st), p.dir / "train.log");
      running.emplace(pid, p);
      std::fprintf(stderr, "  started %s seed %llu%s\n", p.arm.label.c_str(),
                   static_cast<unsigned long long>(p.seed),
                   st == RunState::kResumable ? " (resuming)" : "");
    }
    for (const int signals = g_signals.load(); forwarded < signals; ++forwarded)
      for (const auto& [pid, p] : running) kill(pid, SIGINT);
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
    if (WIFEXITED(status) && WEXITSTATUS(status) == 0) {
      std::fprintf(stderr, "  finished %s seed %llu\n", p.arm.label.c_str(),
                   static_cast<unsigned long long>(p.seed));
    } else if (!stopping()) {
      outcome.failed.push_back(p.arm.label + " seed " + std::to_string(p.seed) + " (see " +
                               (p.dir / "train.log").string() + ")");
    }
  }
  return outcome;
}

// summary.json, the table, and curves.png. The summary is complete before
// the plot is drawn, and a plot that fails (no gnuplot, say) is a warning
// that leaves no curves.png, not an error that hides the summary.
int finish(const CompareOptions& opt, const std::vector<Pair>& pairs, const fs::path& out) {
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
  try {
    plot_runs(runs, out / "curves.png", opt.metric, opt.env, labels);
  } catch (const Error& e) {
    std::fflush(stdout);
    std::fprintf(stderr,
                 "posa compare: warning: no curves.png: %s; %s is complete (draw the curves with "
                 "posa plot %s -o %s)\n",
                 e.what(), (out / "summary.json").c_str(), out.c_str(),
                 (out / "curves.png").c_str());
    std::printf("wrote %s\n", (out / "summary.json").c_str());
    return 0;
  }
  std::printf("wrote %s and %s\n", (out / "summary.json").c_str(), (out / "curves.png").c_str());
  return 0;
}

// The pairs of the comparison, and what each needs; runs that start again
// say why.
std::vector<std::pair<Pair, RunState>> plan(const std::vector<Pair>& pairs,
                                            const CompareOptions& opt, int& complete) {
  std::vector<std::pair<Pair, RunState>> todo;
  complete = 0;
  for (const auto& p : pairs) {
    std::string why;
    const RunState st = inspect(p, opt, why);
    if (!why.empty()) std::fprintf(stderr, "  %s starts again: %s\n", p.dir.c_str(), why.c_str());
    if (st == RunState::kComplete) {
      ++complete;
    } else {
      todo.emplace_back(p, st);
    }
  }
  return todo;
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
  std::set<std::uint64_t> seeds;
  for (const auto seed : opt.seeds)
    POSA_REQUIRE(seeds.insert(seed).second,
                 "--seeds: " + std::to_string(seed) + " is listed twice");
  if (!opt.train_config.empty())
    POSA_REQUIRE(fs::exists(opt.train_config),
                 "--train-config " + opt.train_config + ": no such file");
  const std::vector<Arm> arms = checked_arms(opt);
  const fs::path out = opt.out;
  const io::DirectoryLock lock(out);  // one compare per directory

  // Without SA_RESTART, so that a signal interrupts the waits below.
  struct sigaction action {};
  action.sa_handler = on_compare_signal;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
  std::vector<Pair> pairs;
  for (const auto& arm : arms)
    for (auto s : opt.seeds)
      pairs.push_back({arm, s, out / arm.dir_name / ("seed" + std::to_string(s))});
  wait_for_writers(pairs);
  int complete = 0;
  const auto todo =
      stopping() ? decltype(plan(pairs, opt, complete)){} : plan(pairs, opt, complete);
  const int cores = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  const int jobs = opt.jobs > 0 ? opt.jobs : std::max(1, cores / opt.threads);
  std::fprintf(stderr,
               "posa compare: %s, %zu runs (%d complete, %zu to run), %d at a time, %d thread%s "
               "each -> %s\n",
               opt.env.c_str(), pairs.size(), complete, todo.size(), jobs, opt.threads,
               opt.threads == 1 ? "" : "s", out.c_str());
  const Outcome outcome = run_all(todo, opt, jobs);
  if (stopping()) {
    std::fprintf(stderr, "interrupted: %s; run the same command again to continue\n",
                 g_signals.load() > 1 ? "the runs stopped at once, each at its last checkpoint"
                                      : "the runs saved their checkpoints");
    return 130;
  }
  if (!outcome.failed.empty()) {
    std::string list;
    for (const auto& f : outcome.failed) list += (list.empty() ? "" : "; ") + f;
    throw Error("compare: " + std::to_string(outcome.failed.size()) + " run(s) failed: " + list);
  }
  return finish(opt, pairs, out);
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
