// _posa.Policy: the policy of a run directory's checkpoint, without its
// trainer: batched actions (observation normaliser and clipping to the
// task's bounds included), evaluation episodes as `posa eval` runs them,
// and videos (or their frames) as `posa record` draws them.

#include <pybind11/stl.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "bindings.hpp"
#include "posa/algo/evaluate.hpp"
#include "posa/algo/record.hpp"
#include "posa/algo/saved_policy.hpp"
#include "posa/algo/task.hpp"
#include "posa/core/rng.hpp"
#include "python_env.hpp"

namespace posa::python {
namespace {

class PyPolicy {
 public:
  // `make_env`: a factory of the run's environment (a Python one), or
  // None for a posa id. Acting needs no environment where the checkpoint
  // holds the task's action bounds; evaluating and recording make one
  // when first asked.
  PyPolicy(const std::string& run_dir, std::uint64_t seed, bool best, const py::object& make_env)
      : saved_(with_value_errors([&] {
          const std::filesystem::path dir(run_dir);
          return best ? algo::read_best_policy(dir) : algo::read_policy(dir);
        })),
        make_env_(make_env.is_none() ? nullptr : python_env_factory(make_env)),
        noise_(seed, 0xA1) {
    if (saved_.action_low.size() == 0) {  // an older checkpoint: the task's bounds
      saved_.action_low = task().action_low();
      saved_.action_high = task().action_high();
    }
  }

  // obs: (obs_dim,) or (B, obs_dim); actions of the same leading shape.
  py::array_t<double> act(const py::handle& observations, bool deterministic) {
    const auto o = real_array(observations, "observations");
    const Index d = saved_.policy.obs_dim();
    const bool single = o.ndim() == 1;
    if ((single && o.shape(0) != d) || (!single && (o.ndim() != 2 || o.shape(1) != d)))
      throw py::value_error("observations have shape " + shape_text(o) + ", expected (" +
                            std::to_string(d) + ",) or (B, " + std::to_string(d) + ")");
    require_finite(o.data(), o.size(), "observations");
    const Index batch = single ? 1 : o.shape(0);
    saved_.observe(Eigen::Map<const MatrixD>(o.data(), d, batch), obs_);
    if (deterministic) {
      action_ = saved_.policy.mean(obs_, ws_);
    } else {
      saved_.policy.sample(obs_, noise_, action_, xi_, ws_);
    }
    return clipped(single);
  }

  py::dict evaluate(int episodes, bool deterministic, std::uint64_t seed) {
    const algo::Evaluation e = with_value_errors(
        [&] { return algo::evaluate_policy(saved_, task(), episodes, deterministic, seed); });
    return py::dict(py::arg("env") = saved_.spec.env, py::arg("episodes") = episodes,
                    py::arg("deterministic") = deterministic, py::arg("mean") = e.mean,
                    py::arg("std") = e.std, py::arg("min") = e.min, py::arg("max") = e.max,
                    py::arg("returns") = e.returns, py::arg("lengths") = e.lengths,
                    py::arg("iteration") = saved_.iteration,
                    py::arg("total_steps") = saved_.total_steps);
  }

  // posa record's video into `out`; its summary as a dict.
  py::dict record(const std::string& out, const algo::RecordSettings& settings) {
    const algo::Recording rec = with_value_errors([&] {
      const py::gil_scoped_release unlocked;
      render::SceneRenderer renderer(task(), settings.view);
      return algo::record_video(saved_, task(), settings, renderer, out);
    });
    return summary(rec, out);
  }

  // The frames posa record would encode, as a (frames, height, width, 3)
  // uint8 array, and the same summary.
  py::tuple frames(const algo::RecordSettings& settings) {
    std::vector<std::uint8_t> pixels;
    const algo::Recording rec = with_value_errors([&] {
      const py::gil_scoped_release unlocked;
      render::SceneRenderer renderer(task(), settings.view);
      return algo::record_policy(saved_, task(), settings, renderer, [&](const render::Frame& f) {
        pixels.insert(pixels.end(), f.rgb.begin(), f.rgb.end());
      });
    });
    py::array_t<std::uint8_t> array(
        {static_cast<py::ssize_t>(rec.frames), static_cast<py::ssize_t>(settings.view.height),
         static_cast<py::ssize_t>(settings.view.width), static_cast<py::ssize_t>(3)});
    std::copy(pixels.begin(), pixels.end(), array.mutable_data());
    return py::make_tuple(array, summary(rec, ""));
  }

  [[nodiscard]] std::string config_json() const {
    nlohmann::json j = saved_.spec;
    return j.dump();
  }
  [[nodiscard]] const algo::SavedPolicy& saved() const { return saved_; }

 private:
  py::array_t<double> clipped(bool single) const {
    const Index m = action_.rows(), batch = action_.cols();
    py::array_t<double> out = single ? py::array_t<double>(m) : py::array_t<double>({batch, m});
    double* data = out.mutable_data();
    const VectorD& lo = saved_.action_low;
    const VectorD& hi = saved_.action_high;
    for (Index b = 0; b < batch; ++b)
      for (Index j = 0; j < m; ++j)
        data[b * m + j] = std::clamp(static_cast<double>(action_(j, b)), lo[j], hi[j]);
    return out;
  }

  py::dict summary(const algo::Recording& rec, const std::string& out) const {
    std::vector<double> returns;
    std::vector<int> lengths;
    for (const algo::Episode& e : rec.episodes) {
      returns.push_back(e.episode_return);
      lengths.push_back(e.length);
    }
    return py::dict(py::arg("out") = out, py::arg("env") = saved_.spec.env,
                    py::arg("frames") = rec.frames, py::arg("fps") = rec.fps,
                    py::arg("stride") = rec.stride, py::arg("returns") = returns,
                    py::arg("lengths") = lengths);
  }

  // The run's task, made on first use: by the factory given, else from
  // the run's id (a ValueError that says to pass env= when posa cannot
  // make it).
  env::Env& task() {
    if (task_) return *task_;
    const py::gil_scoped_acquire gil;  // a Python factory needs it (callers may have released it)
    task_ = with_value_errors([&] {
      if (make_env_) return make_env_();
      try {
        return algo::make_task(saved_.spec);
      } catch (const Error& e) {
        throw Error(std::string(e.what()) +
                    "; for a run of a Python environment pass it again: "
                    "posa.load(DIR, env=<the object, its class or a factory>)");
      }
    });
    return *task_;
  }

  algo::SavedPolicy saved_;
  env::EnvFactory make_env_;
  std::unique_ptr<env::Env> task_;
  Rng noise_;
  policy::GaussianPolicy::Workspace ws_;
  Matrix obs_, action_, xi_;
};

}  // namespace

void bind_policy(py::module_& m) {
  py::class_<algo::RecordSettings>(m, "RecordSettings",
                                   "What posa record draws (see Policy.record).")
      .def(py::init([](int episodes, bool deterministic, const std::string& size,
                       const std::string& camera, double fps, int max_steps, std::uint64_t seed) {
             algo::RecordSettings s;
             s.episodes = episodes;
             s.deterministic = deterministic;
             with_value_errors([&] { render::parse_size(size, s.view, "size"); });
             s.view.camera = camera;
             s.fps = fps;
             s.max_steps = max_steps;
             s.seed = seed;
             return s;
           }),
           py::arg("episodes"), py::arg("deterministic"), py::arg("size"), py::arg("camera"),
           py::arg("fps"), py::arg("max_steps"), py::arg("seed"));
  m.def(
      "evaluation_seeds",
      [](std::uint64_t seed, int episodes) { return algo::evaluation_seeds(seed, episodes); },
      py::arg("seed"), py::arg("episodes"), "The reset seeds of posa eval's episodes for --seed.");
  py::class_<PyPolicy>(m, "Policy", "The policy of a run's checkpoint (see posa.load).")
      .def(py::init<const std::string&, std::uint64_t, bool, const py::object&>(),
           py::arg("run_dir"), py::arg("seed") = 0, py::arg("best") = false,
           py::arg("make_env") = py::none())
      .def("act", &PyPolicy::act, py::arg("obs"), py::arg("deterministic") = true)
      .def("evaluate", &PyPolicy::evaluate, py::arg("episodes") = 10,
           py::arg("deterministic") = false, py::arg("seed") = 12345)
      .def("record", &PyPolicy::record, py::arg("out"), py::arg("settings"))
      .def("frames", &PyPolicy::frames, py::arg("settings"))
      .def_property_readonly("config_json", &PyPolicy::config_json)
      .def_property_readonly(
          "partition", [](const PyPolicy& p) { return p.saved().policy.partition().blocks(); })
      .def_property_readonly("iteration", [](const PyPolicy& p) { return p.saved().iteration; })
      .def_property_readonly("total_steps", [](const PyPolicy& p) { return p.saved().total_steps; })
      .def_property_readonly("obs_dim",
                             [](const PyPolicy& p) { return p.saved().policy.obs_dim(); })
      .def_property_readonly("act_dim",
                             [](const PyPolicy& p) { return p.saved().policy.act_dim(); });
}

}  // namespace posa::python
