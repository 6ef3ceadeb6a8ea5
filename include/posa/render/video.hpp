#pragma once
// Video files from frames: raw RGB frames are piped into ffmpeg, which
// encodes an MP4 (H.264, yuv420p, odd sides padded to even) or a GIF (one
// palette made from the whole clip), chosen by the file's extension.
// ffmpeg comes from $POSA_FFMPEG, else the PATH; a missing ffmpeg, a
// failing encode (with ffmpeg's own last message) and a wrong extension
// are one-line Errors. The file appears only when complete: ffmpeg writes
// a hidden DIR/.NAME.part, renamed over NAME by close(); a writer
// destroyed without close() (an Error in between) stops ffmpeg and
// removes the partial file.

#include <sys/types.h>

#include <filesystem>
#include <string>

#include "posa/render/renderer.hpp"

namespace posa::render {

enum class VideoFormat { mp4, gif };
// From the extension (.mp4 or .gif, any case); an Error otherwise.
VideoFormat video_format(const std::filesystem::path& path);
// The ffmpeg program to run; an Error saying how to get one when there is none.
std::string find_ffmpeg();

class VideoWriter {
 public:
  // Starts ffmpeg for frames of width x height at `fps` frames per second.
  VideoWriter(const std::filesystem::path& out, int width, int height, double fps);
  ~VideoWriter();
  VideoWriter(const VideoWriter&) = delete;
  VideoWriter& operator=(const VideoWriter&) = delete;

  // One frame of the writer's size (an Error otherwise, or when ffmpeg
  // has stopped reading).
  void write(const Frame& frame);
  // Ends the stream, waits for ffmpeg and puts the file in place.
  void close();
  [[nodiscard]] int frames() const { return frames_; }

 private:
  void abandon() noexcept;
  [[nodiscard]] std::string ffmpeg_message() const;

  std::filesystem::path out_, part_, log_;
  int width_, height_;
  int pipe_ = -1;  // ffmpeg's standard input
  pid_t pid_ = -1;
  int frames_ = 0;
};

}  // namespace posa::render
