// _posa.train: posa train from Python, into the same run directory
// (config.json, progress.csv, checkpoint.posa). The task is an id, or a
// Python factory of environments with Gymnasium's methods (PythonEnv).
// Ctrl-C stops the run at its next iteration, saved, and raises
// KeyboardInterrupt. The run's alarms are RuntimeWarnings.

#include <pybind11/stl.h>

#include <optional>
#include <set>
#include <string>
#include <vector>

#include "bindings.hpp"
#include "posa/algo/loop.hpp"
#include "posa/algo/run_dir.hpp"
#include "posa/algo/task.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/algo/training_alarms.hpp"
#include "posa/algo/training_eval.hpp"
#include "posa/algo/training_video.hpp"
#include "python_env.hpp"

namespace posa::python {
namespace {

algo::RunSpec spec_from(const py::dict& settings) {
  algo::RunSpec spec;
  for (const auto& [key, value] : settings) {
    const std::string name = py::str(key);
    const algo::Setting* s = algo::find_setting(name);
    if (s == nullptr)
      throw py::value_error("unknown setting '" + name + "' (see posa train --help)");
    if (s->repeatable && (py::isinstance<py::list>(value) || py::isinstance<py::tuple>(value))) {
      for (const auto& item : value) with_value_errors([&] { s->set(spec, setting_text(item)); });
    } else {
      with_value_errors([&] { s->set(spec, setting_text(value)); });
    }
  }
  return spec;
}

// The names of the settings `settings` sets, as the table spells them.
std::set<std::string> given_names(const py::dict& settings) {
  std::set<std::string> given;
  for (const auto& item : settings)
    given.insert(std::string(algo::find_setting(std::string(py::str(item.first)))->name));
  return given;
}

// A fresh run of `spec`, or the run in `resume` changed by the settings
// the caller gave (`given`), as posa train --resume changes it: steps,
// threads and the checkpoint settings may change, any other must be the
// run's own (a ValueError naming the keyword otherwise).
std::unique_ptr<algo::Trainer> make_trainer(const algo::RunSpec& spec,
                                            const std::set<std::string>& given,
                                            const std::string& resume,
                                            const env::EnvFactory& factory) {
  if (!resume.empty())
    return algo::resume_trainer(resume, dist::single_process(), factory,
                                algo::resume_changes(spec, given, [](const algo::Setting& s) {
                                  return std::string(s.name);
                                }));
  return factory ? std::make_unique<algo::Trainer>(spec, factory)
                 : std::make_unique<algo::Trainer>(spec);
}

// The run's alarms (algo::TrainingAlarms) as RuntimeWarnings. A warning
// filter that makes them errors stops the run at that iteration, saved,
// and the error is raised once the loop has ended.
class AlarmWarnings {
 public:
  explicit AlarmWarnings(const algo::RunSpec& spec) : alarms_(spec) {}
  void after_iteration(const algo::IterationStats& s) {
    const std::vector<std::string> raised = alarms_.after_iteration(s);
    if (raised.empty()) return;
    const py::gil_scoped_acquire gil;
    for (const std::string& alarm : raised)
      if (!error_ && PyErr_WarnEx(PyExc_RuntimeWarning, alarm.c_str(), 1) != 0)
        error_.emplace();  // takes the exception, and clears it
  }
  [[nodiscard]] bool failed() const { return error_.has_value(); }
  void raise_if_failed() {
    if (error_) throw std::move(*error_);
  }

 private:
  algo::TrainingAlarms alarms_;
  std::optional<py::error_already_set> error_;
};

// Runs the loop with the GIL released; asks Python for Ctrl-C between
// iterations. Returns whether it was interrupted.
bool run(algo::Trainer& trainer, algo::RunDirectory& dir, const py::object& progress,
         algo::TrainingEvaluator* evaluator, algo::TrainingRecorder* recorder) {
  bool interrupted = false;
  const std::string rank = algo::critic_rank_warning(trainer.spec(), trainer.estimator(),
                                                     trainer.envs().env(0).true_partition());
  if (!rank.empty() && PyErr_WarnEx(PyExc_RuntimeWarning, rank.c_str(), 1) != 0)
    throw py::error_already_set();
  AlarmWarnings alarms(trainer.spec());
  algo::LoopHooks hooks;
  hooks.stop = [&interrupted, &alarms, evaluator] {
    const py::gil_scoped_acquire gil;
    if (PyErr_CheckSignals() != 0) {
      PyErr_Clear();
      interrupted = true;
    }
    return interrupted || alarms.failed() || (evaluator != nullptr && evaluator->reached_target());
  };
  hooks.after_iteration = [&](const algo::IterationStats& s) {
    if (recorder != nullptr) recorder->after_iteration(trainer);
    if (evaluator != nullptr) evaluator->after_iteration(trainer);
    alarms.after_iteration(s);
    if (progress.is_none()) return;
    const py::gil_scoped_acquire gil;
    progress(s.iteration, s.total_steps, s.episode_return_mean);
  };
  {
    const py::gil_scoped_release unlocked;
    algo::run_loop(trainer, &dir, hooks);
  }
  alarms.raise_if_failed();
  return interrupted;
}

std::string train(const py::dict& settings, const py::object& make_env, const std::string& out,
                  bool overwrite, const std::string& resume, const py::object& progress) {
  const algo::RunSpec spec = spec_from(settings);
  const std::set<std::string> given = given_names(settings);
  if (!resume.empty() && (!out.empty() || overwrite))
    throw py::value_error(std::string(out.empty() ? "overwrite" : "out") +
                          " cannot be used with resume: a resumed run continues in its own "
                          "directory");
  const env::EnvFactory factory = make_env.is_none() ? nullptr : python_env_factory(make_env);
  std::unique_ptr<algo::Trainer> trainer;
  {
    const py::gil_scoped_release unlocked;  // the factory takes the GIL itself
    trainer = with_value_errors([&] { return make_trainer(spec, given, resume, factory); });
  }
  const std::filesystem::path dir = !resume.empty() ? std::filesystem::path(resume)
                                    : out.empty()   ? algo::default_run_dir(trainer->spec())
                                                    : std::filesystem::path(out);
  // A run that cannot record fails before its directory is made; the
  // recorder's GL context is current on this thread, where the loop runs.
  std::optional<algo::TrainingRecorder> recorder;
  if (trainer->spec().video_every > 0) {
    const py::gil_scoped_release unlocked;  // a Python factory takes the GIL itself
    with_value_errors([&] {
      recorder.emplace(trainer->spec(), factory ? factory : algo::task_factory(trainer->spec()),
                       dir);
    });
  }
  algo::RunDirectory run_dir = with_value_errors([&] {
    return resume.empty() ? algo::RunDirectory::create(dir, overwrite)
                          : algo::RunDirectory::open(dir);
  });
  const long resume_after = resume.empty() ? -1 : trainer->iteration();
  run_dir.start(trainer->spec(), resume_after);
  std::optional<algo::TrainingEvaluator> evaluator;
  if (trainer->spec().eval_every > 0) {
    const py::gil_scoped_release unlocked;  // a Python factory takes the GIL itself
    evaluator.emplace(trainer->spec(), factory ? factory : algo::task_factory(trainer->spec()),
                      &run_dir, resume_after);
    // The evaluation a crash cut off, as posa train --resume does it.
    if (resume_after >= 0) with_value_errors([&] { evaluator->finish_cut_off(*trainer); });
  }
  if (run(*trainer, run_dir, progress, evaluator ? &*evaluator : nullptr,
          recorder ? &*recorder : nullptr)) {
    PyErr_SetString(PyExc_KeyboardInterrupt,
                    ("interrupted: saved iteration " + std::to_string(trainer->iteration()) +
                     " to " + dir.string() + "; continue with posa.train(resume=...)")
                        .c_str());
    throw py::error_already_set();
  }
  return dir.string();
}

}  // namespace

void bind_train(py::module_& m) {
  m.def("train", &train, py::arg("settings"), py::arg("make_env") = py::none(), py::arg("out") = "",
        py::arg("overwrite") = false, py::arg("resume") = "", py::arg("progress") = py::none(),
        "Trains a run (see posa.train); returns its directory.");
}

}  // namespace posa::python
