#pragma once
// Pictures of a policy at work: the episodes of `posa eval` (the same
// reset seeds and action noise, so recorded episode k is evaluated
// episode k), drawn every `stride` environment steps, where
// stride = max(1, round(1 / (fps * dt))) for the task's step duration dt:
// the video plays in real time at 1 / (stride * dt) frames per second
// (Hopper-v4, dt = 8 ms, fps 30: stride 4, 31.25 frames per second). An
// episode of length L gives floor(L / stride) + 1 frames (its first frame
// is the state after the reset).

#include <cstdint>
#include <filesystem>
#include <functional>
#include <vector>

#include "posa/algo/evaluate.hpp"
#include "posa/render/renderer.hpp"

namespace posa::algo {

struct RecordSettings {
  int episodes = 1;
  bool deterministic = false;
  render::RenderSettings view;
  double fps = 30.0;  // wanted; the video's rate is the nearest real-time one
  int max_steps = 0;  // per episode; 0: each episode to its end
  std::uint64_t seed = 0;
};

struct Recording {
  std::vector<Episode> episodes;
  int frames = 0;
  int stride = 1;
  double fps = 0.0;           // of the video: 1 / (stride * dt)
  double draw_seconds = 0.0;  // in the renderer (scene, GL, read back)
  double sink_seconds = 0.0;  // in the sink (the encoder's pipe)
};

// The frame stride for a task's step duration (an Error unless dt > 0 and
// fps > 0).
int frame_stride(double dt, double fps);

using FrameSink = std::function<void(const render::Frame&)>;

// Plays settings.episodes episodes of `saved` on `task`, passing each
// frame to `sink` as it is drawn. An Error when the task does not fit the
// policy or cannot be rendered.
Recording record_policy(SavedPolicy& saved, env::Env& task, const RecordSettings& settings,
                        render::SceneRenderer& renderer, const FrameSink& sink);

// record_policy into a video file (render/video.hpp), written atomically;
// settings.view must be the renderer's size.
Recording record_video(SavedPolicy& saved, env::Env& task, const RecordSettings& settings,
                       render::SceneRenderer& renderer, const std::filesystem::path& out);

}  // namespace posa::algo
