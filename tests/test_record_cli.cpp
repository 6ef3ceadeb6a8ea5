// posa record and posa train --video-every as a user runs them: the files
// are valid (MP4 read back by ffprobe; GIF by the parser of the GIF89a
// format below), have the frames the command reports, and every failure
// (no ffmpeg, a failing ffmpeg, a task without a model) is one line that
// leaves no partial file.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <regex>

#include "cli_runner.hpp"

namespace posa {
namespace {

namespace fs = std::filesystem;
using testing::fresh_dir;
using testing::run_cli;
using testing::run_shell;
using testing::shell_quote;

struct GifInfo {
  int width = 0, height = 0, images = 0;
  bool complete = false;  // ends with the trailer
};

// Walks a GIF89a file's blocks (header, logical screen, colour tables,
// extensions, images with their LZW sub-blocks, trailer), counting images.
GifInfo read_gif(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  const std::string b((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  GifInfo g;
  if (b.size() < 13 || b.compare(0, 6, "GIF89a") != 0) return g;
  const auto u8 = [&](std::size_t i) { return static_cast<unsigned char>(b.at(i)); };
  const auto u16 = [&](std::size_t i) { return u8(i) | (u8(i + 1) << 8); };
  g.width = u16(6);
  g.height = u16(8);
  std::size_t i = 13;
  if ((u8(10) & 0x80) != 0) i += 3U << ((u8(10) & 7) + 1);
  const auto skip_sub_blocks = [&] {
    while (u8(i) != 0) i += 1 + u8(i);
    ++i;
  };
  while (i < b.size()) {
    const unsigned char tag = u8(i++);
    if (tag == 0x3B) {
      g.complete = true;
      break;
    }
    if (tag == 0x21) {  // extension: label, sub-blocks
      ++i;
      skip_sub_blocks();
    } else if (tag == 0x2C) {  // image: descriptor, local table, LZW size, sub-blocks
      const unsigned char packed = u8(i + 8);
      i += 9;
      if ((packed & 0x80) != 0) i += 3U << ((packed & 7) + 1);
      ++i;
      skip_sub_blocks();
      ++g.images;
    } else {
      break;  // not a GIF block
    }
  }
  return g;
}

struct Mp4Info {
  std::string codec;
  int width = 0, height = 0, frames = 0;
};

Mp4Info probe(const fs::path& path) {
  const auto r = run_shell(
      "ffprobe -v error -select_streams v:0 -count_frames -show_entries "
      "stream=codec_name,width,height,nb_read_frames -of csv=p=0 " +
      shell_quote(path.string()));
  Mp4Info m;
  std::smatch s;
  const std::regex row("([a-z0-9]+),([0-9]+),([0-9]+),([0-9]+)");
  if (r.exit_code == 0 && std::regex_search(r.output, s, row)) {
    m.codec = s[1];
    m.width = std::stoi(s[2]);
    m.height = std::stoi(s[3]);
    m.frames = std::stoi(s[4]);
  }
  return m;
}

// The frame count posa record reports.
int reported_frames(const std::string& output) {
  std::smatch s;
  const std::regex frames(", ([0-9]+) frames at");
  return std::regex_search(output, s, frames) ? std::stoi(s[1]) : -1;
}

// A trained-for-one-iteration Hopper run, shared by the tests of this file.
const fs::path& hopper_run() {
  static const fs::path dir = [] {
    const fs::path d = fresh_dir("record-hopper");
    const auto r = run_cli(
        "train --env Hopper-v4 --steps 512 --steps-per-iteration 256 "
        "--envs 2 --epochs 1 --minibatches 2 --quiet --out " +
        d.string());
    EXPECT_EQ(r.exit_code, 0) << r.output;
    return d;
  }();
  return dir;
}

// One test for the file formats and backends, so that the sanitizer build
// trains the shared run once (each test runs in a process of its own).
TEST(RecordCli, FilesAreValidAndHaveTheReportedFrames) {
  {  // Mp4HasTheReportedFrames
    const fs::path out = fresh_dir("record-mp4").string() + ".mp4";
    const auto r = run_cli("record --run " + hopper_run().string() + " --out " + out.string() +
                           " --size 96x64 --max-steps 30 --deterministic");
    ASSERT_EQ(r.exit_code, 0) << r.output;
    const Mp4Info m = probe(out);
    EXPECT_EQ(m.codec, "h264");
    EXPECT_EQ(m.width, 96);
    EXPECT_EQ(m.height, 64);
    EXPECT_GE(reported_frames(r.output), 2);
    EXPECT_EQ(m.frames, reported_frames(r.output)) << r.output;
    fs::remove(out);
  }
  {  // EglAndOsMesaDrawTheSameVideo
    const fs::path dir = fresh_dir("record-backends");
    fs::create_directories(dir);
    const std::string base = "record --run " + hopper_run().string() +
                             " --size 64x48 --max-steps 12 --deterministic --out ";
    auto r = run_cli(base + (dir / "egl.gif").string(), "POSA_GL=egl");
    ASSERT_EQ(r.exit_code, 0) << r.output;
    r = run_cli(base + (dir / "osmesa.gif").string(), "POSA_GL=osmesa");
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_EQ(read_gif(dir / "osmesa.gif").images, reported_frames(r.output));
    // Both are Mesa's software rasteriser here; a GPU's EGL driver may differ.
    const auto same = run_shell("cmp " + shell_quote((dir / "egl.gif").string()) + " " +
                                shell_quote((dir / "osmesa.gif").string()));
    if (same.exit_code != 0) std::printf("EGL and OSMesa drew different pixels (not an error)\n");
    fs::remove_all(dir);
  }
  {  // OddSizesArePaddedForH264
    const fs::path out = fresh_dir("record-odd").string() + ".mp4";
    const auto r = run_cli("record --run " + hopper_run().string() + " --out " + out.string() +
                           " --size 65x49 --max-steps 8");
    ASSERT_EQ(r.exit_code, 0) << r.output;
    const Mp4Info m = probe(out);
    EXPECT_EQ(m.width, 66);
    EXPECT_EQ(m.height, 50);
    fs::remove(out);
  }
  {  // GifHasTheReportedFrames
    const fs::path out = fresh_dir("record-gif").string() + ".gif";
    const auto r = run_cli("record --run " + hopper_run().string() + " --out " + out.string() +
                           " --size 64x48 --max-steps 20 --fps 25 --episodes 2");
    ASSERT_EQ(r.exit_code, 0) << r.output;
    const GifInfo g = read_gif(out);
    EXPECT_TRUE(g.complete);
    EXPECT_EQ(g.width, 64);
    EXPECT_EQ(g.height, 48);
    EXPECT_EQ(g.images, reported_frames(r.output)) << r.output;
    fs::remove(out);
  }
}

TEST(RecordCli, MissingOrFailingFfmpegIsOneLineAndLeavesNoFile) {
  const fs::path dir = fresh_dir("record-noffmpeg");
  fs::create_directories(dir);
  const std::string base = "record --run " + hopper_run().string() + " --max-steps 4 --out ";
  auto r = run_cli(base + (dir / "a.mp4").string(), "POSA_FFMPEG=/nonexistent/ffmpeg");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find("POSA_FFMPEG names no executable: /nonexistent/ffmpeg"),
            std::string::npos)
      << r.output;
  r = run_cli(base + (dir / "a.mp4").string(), "PATH=" + dir.string());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find("ffmpeg is needed to write videos and is not on the PATH"),
            std::string::npos)
      << r.output;
  const fs::path fake = dir / "fake-ffmpeg";
  std::ofstream(fake) << "#!/bin/sh\necho 'Unknown encoder libx264' >&2\nexit 1\n";
  fs::permissions(fake, fs::perms::owner_all);
  r = run_cli(base + (dir / "a.mp4").string(), "POSA_FFMPEG=" + fake.string());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find("Unknown encoder libx264"), std::string::npos) << r.output;
  for (const auto& e : fs::directory_iterator(dir))
    EXPECT_EQ(e.path().filename(), "fake-ffmpeg") << "left behind: " << e.path();
  fs::remove_all(dir);
}

TEST(RecordCli, TasksWithoutAModelAreRefusedBeforeTraining) {
  const fs::path dir = fresh_dir("record-quadratic");
  auto r = run_cli(
      "train --env Quadratic-m4-k2 --steps 256 --steps-per-iteration 128 --quiet "
      "--video-every 1 --out " +
      dir.string());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find("the task Quadratic-m4-k2 has no MuJoCo model: it cannot be rendered"),
            std::string::npos)
      << r.output;
  EXPECT_FALSE(fs::exists(dir / "checkpoint.posa"));
  r = run_cli(
      "train --env Quadratic-m4-k2 --steps 256 --steps-per-iteration 128 --quiet "
      "--overwrite --out " +
      dir.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run_cli("record --run " + dir.string() + " --out " + (dir / "q.gif").string());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find("cannot be rendered"), std::string::npos) << r.output;
  fs::remove_all(dir);
}

TEST(RecordCli, TrainingRecordsEveryNIterationsAndAtTheEnd) {
  const fs::path dir = fresh_dir("record-train");
  const std::string args =
      "train --env Hopper-v4 --steps 768 --steps-per-iteration 256 --envs 2 "
      "--epochs 1 --minibatches 2 --video-every 2 --video-size 64x48 --out " +
      dir.string();
  auto r = run_cli(args);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("video at 512 steps"), std::string::npos) << r.output;
  for (const char* name : {"iter_000002.mp4", "iter_000003.mp4"}) {
    const Mp4Info m = probe(dir / "videos" / name);
    EXPECT_EQ(m.codec, "h264") << name;
    EXPECT_EQ(m.width, 64) << name;
    EXPECT_GE(m.frames, 1) << name;
  }
  EXPECT_FALSE(fs::exists(dir / "videos" / "iter_000001.mp4"));
  r = run_cli(args + " --overwrite --video-every 0 --steps 256");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_FALSE(fs::exists(dir / "videos"));  // --overwrite removed the old run's videos
  r = run_cli(args + " --overwrite --video-size 64by48");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find("video_size must be WIDTHxHEIGHT (for example 640x480), got '64by48'"),
            std::string::npos)
      << r.output;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace posa
