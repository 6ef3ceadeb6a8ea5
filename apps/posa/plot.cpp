// `posa plot DIR... -o FILE.png [--metric COLUMN]`: learning curves of
// runs, grouped by estimator, mean and a 95% band over seeds, drawn with
// gnuplot's PNG terminal.

#include "plot.hpp"

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <random>

#include "commands.hpp"
#include "posa/analysis/runs.hpp"
#include "posa/core/error.hpp"

namespace posa::cli {

namespace fs = std::filesystem;

namespace {

bool is_run(const fs::path& dir) {
  return fs::exists(dir / "progress.csv");
}

// A run's label: the directory above it when runs are laid out as
// LABEL/seedS (posa compare's layout), else the estimator in its config.
std::string run_label(const fs::path& run) {
  const std::string name = run.filename().string();
  if (name.rfind("seed", 0) == 0 && run.has_parent_path())
    return run.parent_path().filename().string();
  std::ifstream in(run / "config.json");
  if (in.good()) {
    const auto j = nlohmann::json::parse(in, nullptr, false);
    if (j.is_object() && j.contains("estimator")) return j["estimator"].get<std::string>();
  }
  return name;
}

// Trailing moving average over `window` values, NaNs carried from the last
// value (and the first value back-filled), so that iterations without a
// finished episode do not break the curve.
std::vector<double> smooth(const std::vector<double>& v, std::size_t window) {
  std::vector<double> filled(v.size(), std::nan(""));
  double last = std::nan("");
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!std::isnan(v[i])) last = v[i];
    filled[i] = last;
  }
  double first = std::nan("");
  for (double x : filled)
    if (!std::isnan(x)) {
      first = x;
      break;
    }
  for (double& x : filled)
    if (std::isnan(x)) x = first;
  std::vector<double> out(v.size());
  double sum = 0;
  for (std::size_t i = 0; i < filled.size(); ++i) {
    sum += filled[i];
    if (i >= window) sum -= filled[i - window];
    out[i] = sum / static_cast<double>(std::min(i + 1, window));
  }
  return out;
}

std::string quoted(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'') {
      out += "'\\''";
    } else {
      out += c;
    }
  }
  return out + "'";
}

}  // namespace

std::vector<fs::path> find_runs(const std::vector<fs::path>& dirs) {
  std::vector<fs::path> runs;
  for (const auto& d : dirs) {
    POSA_REQUIRE(fs::is_directory(d), d.string() + ": not a directory");
    if (is_run(d)) {
      runs.push_back(d);
      continue;
    }
    std::vector<fs::path> found;
    for (auto it = fs::recursive_directory_iterator(d); it != fs::recursive_directory_iterator();
         ++it) {
      if (it.depth() > 2) {
        it.disable_recursion_pending();
        continue;
      }
      if (it->is_directory() && is_run(it->path())) found.push_back(it->path());
    }
    std::sort(found.begin(), found.end());
    POSA_REQUIRE(!found.empty(), d.string() + ": no run (progress.csv) in it or below it");
    runs.insert(runs.end(), found.begin(), found.end());
  }
  return runs;
}

void plot_runs(const std::vector<fs::path>& runs, const fs::path& png, const std::string& metric,
               const std::string& title, const std::vector<std::string>& labels) {
  POSA_REQUIRE(!runs.empty(), "nothing to plot");
  POSA_REQUIRE(png.extension() == ".png", png.string() + ": the output must be a .png file");
  // Groups in the order they first appear.
  std::vector<std::string> order;
  std::map<std::string, std::vector<analysis::Progress>> groups;
  POSA_REQUIRE(labels.empty() || labels.size() == runs.size(), "one label per run");
  for (std::size_t i = 0; i < runs.size(); ++i) {
    const fs::path& r = runs[i];
    const std::string label = labels.empty() ? run_label(r) : labels[i];
    if (!groups.count(label)) order.push_back(label);
    auto p = analysis::read_progress(r, analysis::table_of(metric));
    (void)p.column(metric);  // an unknown column is an Error naming the columns
    if (p.rows() > 0) groups[label].push_back(std::move(p));
  }
  const fs::path tmp =
      fs::temp_directory_path() / ("posa-plot-" + std::to_string(std::random_device{}()));
  fs::create_directories(tmp);
  std::string plot_cmd;
  std::size_t max_rows = 0;
  for (const auto& [label, ps] : groups)
    for (const auto& p : ps) max_rows = std::max(max_rows, p.rows());
  const std::size_t window = std::max<std::size_t>(1, max_rows / 50);
  static const char* colours[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd",
                                  "#ff7f0e", "#8c564b", "#e377c2", "#17becf"};
  int g = 0;
  for (const auto& label : order) {
    const auto it = groups.find(label);
    if (it == groups.end()) continue;
    const auto& ps = it->second;
    std::size_t rows = ps.front().rows();
    for (const auto& p : ps) rows = std::min(rows, p.rows());
    std::vector<std::vector<double>> curves;
    for (const auto& p : ps) curves.push_back(smooth(p.column(metric), window));
    const fs::path data = tmp / ("group" + std::to_string(g) + ".dat");
    std::ofstream out(data);
    const auto& steps = ps.front().column("total_steps");
    for (std::size_t i = 0; i < rows; ++i) {
      std::vector<double> at;
      for (const auto& c : curves) at.push_back(c[i]);
      if (std::isnan(at.front())) continue;
      const analysis::MeanInterval mi = analysis::mean_ci95(at);
      out << steps[i] << ' ' << mi.mean << ' ' << mi.lo << ' ' << mi.hi << '\n';
    }
    out.close();
    const std::string colour = colours[g % 8];
    const std::string name =
        label + " (" + std::to_string(ps.size()) + (ps.size() == 1 ? " seed)" : " seeds)");
    plot_cmd += std::string(plot_cmd.empty() ? "plot " : ", ") + quoted(data.string()) +
                " using 1:3:4 with filledcurves fc rgb '" + colour +
                "' fs transparent solid 0.2 noborder notitle, " + quoted(data.string()) +
                " using 1:2 with lines lw 2 lc rgb '" + colour + "' title " + quoted(name);
    ++g;
  }
  POSA_REQUIRE(g > 0, "no run has any rows yet");
  // Drawn beside png and renamed over it once complete: a failing gnuplot
  // leaves no empty or partial png (nor replaces an older one).
  const fs::path drawn =
      png.parent_path() / ("." + png.filename().string() + "." + std::to_string(getpid()) + ".tmp");
  const fs::path script = tmp / "plot.gp";
  {
    std::ofstream s(script);
    s << "set terminal pngcairo size 1000,620 enhanced font 'sans,11'\n"
      << "set output " << quoted(fs::absolute(drawn).string()) << "\n"
      << "set title "
      << quoted(
             title + " (mean and 95% band over seeds" +
             (window > 1 ? "; moving average of " + std::to_string(window) + " iterations)" : ")"))
      << " noenhanced\n"
      << "set xlabel 'environment steps'\nset ylabel "
      << quoted(metric == "episode_return_mean" ? "episode return" : metric) << " noenhanced\n"
      << "set key left top noenhanced\nset grid\nset autoscale xfix\nset format x '%.0s%c'\n"
      << plot_cmd << "\n";
  }
  const std::string cmd =
      "gnuplot " + quoted(script.string()) + " 2>" + quoted((tmp / "gnuplot.err").string());
  const int status = std::system(cmd.c_str());
  std::string err;
  {
    std::ifstream e(tmp / "gnuplot.err");
    std::getline(e, err);
  }
  fs::remove_all(tmp);
  const bool drew = status != -1 && WIFEXITED(status) && WEXITSTATUS(status) == 0;
  std::error_code renamed, ignored;
  if (drew) fs::rename(drawn, png, renamed);
  fs::remove(drawn, ignored);
  POSA_REQUIRE(!drew || !renamed, "cannot write " + png.string() + ": " + renamed.message());
  POSA_REQUIRE(status != -1 && WIFEXITED(status) && WEXITSTATUS(status) != 127,
               "gnuplot not found: install it (apt-get install gnuplot-nox)");
  POSA_REQUIRE(WIFEXITED(status) && WEXITSTATUS(status) == 0,
               "gnuplot failed on " + png.string() + (err.empty() ? "" : ": " + err));
}

namespace {

struct PlotOptions {
  std::vector<std::string> dirs;
  std::string out;
  std::string metric = "episode_return_mean";
  std::string title;
};

}  // namespace

void register_plot(CLI::App& app) {
  auto opt = std::make_shared<PlotOptions>();
  CLI::App* sub =
      app.add_subcommand("plot", "Learning curves of runs (mean and 95% band over seeds) as a PNG");
  sub->add_option("dirs", opt->dirs, "Run directories, or directories of runs (posa compare's)")
      ->required();
  sub->add_option("-o,--output", opt->out, "PNG file to write")->required();
  sub->add_option("--metric", opt->metric,
                  "progress.csv column to plot, or an eval.csv one (eval_return_mean)")
      ->capture_default_str();
  sub->add_option("--title", opt->title, "Plot title (default: the directories)");
  add_command(sub, [opt] {
    std::vector<fs::path> dirs(opt->dirs.begin(), opt->dirs.end());
    std::string title = opt->title;
    if (title.empty())
      for (const auto& d : opt->dirs) title += (title.empty() ? "" : ", ") + d;
    const auto runs = find_runs(dirs);
    plot_runs(runs, opt->out, opt->metric, title);
    std::printf("wrote %s (%zu runs)\n", opt->out.c_str(), runs.size());
    return 0;
  });
}

}  // namespace posa::cli
