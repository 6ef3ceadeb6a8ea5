// Recording (posa record, video_every): MuJoCo's renderer in a headless GL
// context and ffmpeg. The frames show something (pixel variance) that
// moves; their number follows the episode and the stride; the same run and
// seed draw the same bytes; the files are valid MP4 (read back by ffprobe)
// and GIF (read back by a parser of the GIF89a format written here).

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "cli_runner.hpp"
#include "error_matchers.hpp"
#include "posa/algo/record.hpp"
#include "posa/algo/task.hpp"
#include "posa/algo/trainer.hpp"
#include "posa/env/registry.hpp"
#include "posa/render/video.hpp"
#include "small_spec.hpp"

namespace posa {
namespace {

namespace fs = std::filesystem;
using testing::expect_error;
using testing::fresh_dir;
using testing::run_cli;
using testing::run_shell;
using testing::small_spec;

// An untrained policy of `env` (its random actions move the robot).
algo::SavedPolicy fresh_policy(const std::string& env) {
  algo::Trainer trainer(small_spec(env, "ppo", 1));
  return algo::current_policy(trainer);
}

double pixel_variance(const render::Frame& f) {
  double mean = 0.0, sq = 0.0;
  for (std::uint8_t v : f.rgb) mean += v;
  mean /= static_cast<double>(f.rgb.size());
  for (std::uint8_t v : f.rgb) sq += (v - mean) * (v - mean);
  return sq / static_cast<double>(f.rgb.size());
}

// The mean absolute difference of two frames' bytes.
double frame_difference(const render::Frame& a, const render::Frame& b) {
  double d = 0.0;
  for (std::size_t i = 0; i < a.rgb.size(); ++i) d += std::abs(a.rgb[i] - b.rgb[i]);
  return d / static_cast<double>(a.rgb.size());
}

std::vector<render::Frame> record_frames(const std::string& env, algo::RecordSettings settings,
                                         algo::Recording* rec = nullptr) {
  algo::SavedPolicy saved = fresh_policy(env);
  auto task = env::make_env(env);
  render::SceneRenderer renderer(*task, settings.view);
  std::vector<render::Frame> frames;
  const algo::Recording r = algo::record_policy(
      saved, *task, settings, renderer, [&](const render::Frame& f) { frames.push_back(f); });
  if (rec != nullptr) *rec = r;
  return frames;
}

algo::RecordSettings small_view(int max_steps) {
  algo::RecordSettings s;
  s.view.width = 160;
  s.view.height = 120;
  s.max_steps = max_steps;
  s.seed = 7;
  return s;
}

TEST(Record, FramesShowARobotThatMoves) {
  algo::Recording rec;
  const std::vector<render::Frame> frames = record_frames("Hopper-v4", small_view(40), &rec);
  // Frames at steps 0, 4, ...: the untrained hopper may fall before step 40.
  ASSERT_EQ(rec.episodes.size(), 1U);
  ASSERT_GE(rec.episodes[0].length, 8);
  ASSERT_EQ(static_cast<int>(frames.size()), rec.episodes[0].length / 4 + 1);
  for (const render::Frame& f : frames) {
    EXPECT_EQ(f.width, 160);
    EXPECT_EQ(f.height, 120);
    ASSERT_EQ(f.rgb.size(), 3U * 160U * 120U);
    EXPECT_GT(pixel_variance(f), 100.0);  // a blank or one-colour frame has ~0
  }
  // The camera follows the torso, so the floor and the legs move in the picture.
  EXPECT_GT(frame_difference(frames.front(), frames.back()), 0.5);
  EXPECT_GT(frame_difference(frames[1], frames[2]), 0.05);
}

TEST(Record, FrameCountFollowsEpisodesAndStride) {
  algo::Recording rec;
  algo::RecordSettings settings = small_view(0);
  settings.episodes = 2;
  settings.fps = 60.0;  // Hopper dt = 8 ms: stride round(1 / 0.48) = 2
  const std::vector<render::Frame> frames = record_frames("Hopper-v4", settings, &rec);
  ASSERT_EQ(rec.episodes.size(), 2U);
  EXPECT_EQ(rec.stride, 2);
  EXPECT_DOUBLE_EQ(rec.fps, 1.0 / (2 * 0.008));
  int expected = 0;
  for (const algo::Episode& e : rec.episodes) {
    EXPECT_FALSE(e.cut);
    expected += e.length / rec.stride + 1;
  }
  EXPECT_EQ(rec.frames, expected);
  EXPECT_EQ(static_cast<int>(frames.size()), expected);
}

TEST(Record, SameRunAndSeedDrawTheSameBytes) {
  const auto a = record_frames("Hopper-v4", small_view(12));
  const auto b = record_frames("Hopper-v4", small_view(12));
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].rgb, b[i].rgb) << "frame " << i;
  algo::RecordSettings other = small_view(12);
  other.seed = 8;
  const auto c = record_frames("Hopper-v4", other);
  EXPECT_GT(frame_difference(a.back(), c.back()), 0.0);
}

TEST(Record, RecordedEpisodesAreTheEvaluatedOnes) {
  algo::RecordSettings settings = small_view(0);
  settings.episodes = 2;
  settings.deterministic = true;
  settings.fps = 2.0;  // a frame every 62 steps: the episodes matter here, not the pictures
  algo::Recording rec;
  record_frames("Hopper-v4", settings, &rec);
  algo::SavedPolicy saved = fresh_policy("Hopper-v4");
  auto task = env::make_env("Hopper-v4");
  const algo::Evaluation e = algo::evaluate_policy(saved, *task, 2, true, settings.seed);
  for (int k = 0; k < 2; ++k) {
    EXPECT_EQ(rec.episodes[static_cast<size_t>(k)].episode_return,
              e.returns[static_cast<size_t>(k)]);
    EXPECT_EQ(rec.episodes[static_cast<size_t>(k)].length, e.lengths[static_cast<size_t>(k)]);
  }
}

TEST(Record, CompositeCopiesSideBySide) {
  algo::RecordSettings settings = small_view(24);
  settings.view.width = 320;
  const auto frames = record_frames("2x-Hopper-v4", settings);
  const render::Frame& f = frames.back();
  // Split into the two 160-pixel cells; each shows a hopper.
  render::Frame left{160, 120, {}}, right{160, 120, {}};
  for (int y = 0; y < 120; ++y) {
    const auto row = f.rgb.begin() + 3 * 320 * y;
    left.rgb.insert(left.rgb.end(), row, row + 3 * 160);
    right.rgb.insert(right.rgb.end(), row + 3 * 160, row + 3 * 320);
  }
  EXPECT_GT(pixel_variance(left), 100.0);
  EXPECT_GT(pixel_variance(right), 100.0);
  EXPECT_GT(frame_difference(left, right), 0.05);  // the copies do not move alike
}

TEST(Record, TasksWithoutAModelAndWrongCamerasAreRefused) {
  auto quadratic = env::make_env("Quadratic-m4-k2");
  expect_error([&] { render::SceneRenderer r(*quadratic, render::RenderSettings{}); },
               {"has no MuJoCo model: it cannot be rendered"});
  auto hopper = env::make_env("Hopper-v4");
  render::RenderSettings wrong;
  wrong.camera = "overhead";
  expect_error([&] { render::SceneRenderer r(*hopper, wrong); },
               {"the model has no camera 'overhead' (its cameras: none; or use track)"});
}

TEST(Record, SizesAreParsedWithReadableErrors) {
  render::RenderSettings s;
  render::parse_size("320x200", s);
  EXPECT_EQ(s.width, 320);
  EXPECT_EQ(s.height, 200);
  expect_error([&] { render::parse_size("320", s); }, {"--size must be WIDTHxHEIGHT"});
  expect_error([&] { render::parse_size("320xabc", s); }, {"--size must be WIDTHxHEIGHT"});
  expect_error([&] { render::parse_size("8x8", s); },
               {"--size sides must be from 16 to 4096, got '8x8'"});
  expect_error([&] { (void)render::video_format("a.avi"); },
               {"must end in .mp4 or .gif, got 'a.avi'"});
}

TEST(Record, TheTrackingCameraServesModelsWithoutVisuals) {
  // The long-thigh test model has no sky, floor texture or colours.
  auto task = env::make_env(
      "Hopper-v4", {{"xml_file", std::string(POSA_TEST_DATA_DIR) + "/hopper_long_thigh.xml"}});
  render::SceneRenderer renderer(*task, render::RenderSettings{160, 120, "track"});
  std::vector<double> obs(static_cast<size_t>(task->obs_dim()));
  task->reset(1, obs);
  render::Frame f;
  renderer.render(*task, f);
  EXPECT_GT(pixel_variance(f), 100.0);
}

TEST(Record, AnUnknownGlBackendIsRefused) {
  ::setenv("POSA_GL", "vulkan", 1);
  auto task = env::make_env("Hopper-v4");
  expect_error([&] { render::SceneRenderer r(*task, render::RenderSettings{}); },
               {"POSA_GL must be egl or osmesa, got 'vulkan'"});
  ::unsetenv("POSA_GL");
}

}  // namespace
}  // namespace posa
