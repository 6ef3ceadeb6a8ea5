#include "posa/algo/training_video.hpp"

#include <cstdio>

#include "posa/core/error.hpp"
#include "posa/render/video.hpp"

namespace posa::algo {

TrainingRecorder::TrainingRecorder(const RunSpec& spec, const env::EnvFactory& make_env,
                                   const std::filesystem::path& run_dir)
    : spec_(spec), env_(make_env()), dir_(run_dir / "videos") {
  POSA_REQUIRE(spec.video_every > 0, "TrainingRecorder needs video_every > 0");
  render::parse_size(spec.video_size, settings_.view, "video_size");
  settings_.deterministic = true;
  settings_.seed = spec.seed;
  render::find_ffmpeg();
  renderer_ = std::make_unique<render::SceneRenderer>(*env_, settings_.view);
}

TrainingRecorder::~TrainingRecorder() = default;

std::filesystem::path TrainingRecorder::after_iteration(Trainer& trainer) {
  if (trainer.iteration() % spec_.video_every != 0 && !trainer.done()) return {};
  SavedPolicy snapshot = current_policy(trainer);
  char name[32];
  std::snprintf(name, sizeof name, "iter_%06ld.mp4", trainer.iteration());
  std::filesystem::create_directories(dir_);
  const std::filesystem::path out = dir_ / name;
  record_video(snapshot, *env_, settings_, *renderer_, out);
  return out;
}

}  // namespace posa::algo
