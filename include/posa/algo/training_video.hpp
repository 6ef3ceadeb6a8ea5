#pragma once
// Videos during training (video_every > 0): after every video_every-th
// iteration and after the last, one deterministic episode of the current
// policy (observation statistics frozen as they are) on an environment of
// its own, drawn at video_size into DIR/videos/iter_NNNNNN.mp4 (atomic:
// algo/record.hpp, render/video.hpp). The GL context, ffmpeg and the
// task's model are checked when the recorder is made, so a run that
// cannot record fails before it trains. Runs on the thread that made it
// (its GL context is current there). Episode seed: that of posa record
// with --seed equal to the run's seed, so `posa record --deterministic
// --seed S` on the saved checkpoint redraws the same episode.

#include <filesystem>
#include <memory>

#include "posa/algo/record.hpp"
#include "posa/algo/trainer.hpp"

namespace posa::algo {

class TrainingRecorder {
 public:
  // For the run directory `run_dir` (DIR/videos is made at the first
  // recording), so that it can be made before the run directory is.
  TrainingRecorder(const RunSpec& spec, const env::EnvFactory& make_env,
                   const std::filesystem::path& run_dir);
  ~TrainingRecorder();
  TrainingRecorder(const TrainingRecorder&) = delete;
  TrainingRecorder& operator=(const TrainingRecorder&) = delete;

  // After an iteration: records when one is due. Returns the file written
  // (empty when none was due).
  std::filesystem::path after_iteration(Trainer& trainer);

 private:
  RunSpec spec_;
  std::unique_ptr<env::Env> env_;
  std::filesystem::path dir_;
  RecordSettings settings_;
  std::unique_ptr<render::SceneRenderer> renderer_;
};

}  // namespace posa::algo
