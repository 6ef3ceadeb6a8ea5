#include "posa/algo/record.hpp"

#include <chrono>
#include <cmath>

#include "posa/core/error.hpp"
#include "posa/render/video.hpp"

namespace posa::algo {
namespace {

using Clock = std::chrono::steady_clock;

double step_duration(env::Env& task) {
  const std::vector<env::RenderView> views = task.render_views();
  POSA_REQUIRE(!views.empty(),
               "the task " + task.id() + " has no MuJoCo model: it cannot be rendered");
  return views.front().dt;
}

}  // namespace

int frame_stride(double dt, double fps) {
  POSA_REQUIRE(dt > 0.0, "the task's step duration must be > 0 to record it");
  POSA_REQUIRE(fps > 0.0, "the frame rate must be > 0, got " + std::to_string(fps));
  return std::max(1, static_cast<int>(std::lround(1.0 / (fps * dt))));
}

Recording record_policy(SavedPolicy& saved, env::Env& task, const RecordSettings& settings,
                        render::SceneRenderer& renderer, const FrameSink& sink) {
  POSA_REQUIRE(settings.episodes >= 1,
               "episodes must be at least 1, got " + std::to_string(settings.episodes));
  POSA_REQUIRE(settings.max_steps >= 0,
               "max_steps must be >= 0, got " + std::to_string(settings.max_steps));
  POSA_REQUIRE(task.obs_dim() == saved.policy.obs_dim() && task.act_dim() == saved.policy.act_dim(),
               "the task " + task.id() + " does not fit the policy's sizes");
  const double dt = step_duration(task);
  Recording rec;
  rec.stride = frame_stride(dt, settings.fps);
  rec.fps = 1.0 / (rec.stride * dt);
  render::Frame frame;
  const StepHook draw = [&](int step) {
    if (step % rec.stride == 0) {
      const auto t0 = Clock::now();
      renderer.render(task, frame);
      const auto t1 = Clock::now();
      sink(frame);
      rec.draw_seconds += std::chrono::duration<double>(t1 - t0).count();
      rec.sink_seconds += std::chrono::duration<double>(Clock::now() - t1).count();
      ++rec.frames;
    }
    return settings.max_steps == 0 || step < settings.max_steps;
  };
  Rng noise(settings.seed, kEvalNoiseStream);
  for (const std::uint64_t reset_seed : evaluation_seeds(settings.seed, settings.episodes))
    rec.episodes.push_back(
        run_episode(saved, task, reset_seed, settings.deterministic, noise, draw));
  return rec;
}

Recording record_video(SavedPolicy& saved, env::Env& task, const RecordSettings& settings,
                       render::SceneRenderer& renderer, const std::filesystem::path& out) {
  const double dt = step_duration(task);
  const double fps = 1.0 / (frame_stride(dt, settings.fps) * dt);
  render::VideoWriter writer(out, settings.view.width, settings.view.height, fps);
  const Recording rec = record_policy(saved, task, settings, renderer,
                                      [&](const render::Frame& f) { writer.write(f); });
  writer.close();
  return rec;
}

}  // namespace posa::algo
