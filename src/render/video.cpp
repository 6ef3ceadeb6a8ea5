#include "posa/render/video.hpp"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <vector>

#include "posa/core/error.hpp"

extern char** environ;

namespace posa::render {
namespace {

bool executable(const std::filesystem::path& p) {
  return access(p.c_str(), X_OK) == 0;
}

// The encoder's arguments after the input: format, codec and filters.
std::vector<std::string> output_arguments(VideoFormat format) {
  if (format == VideoFormat::mp4)
    return {"-vf",       "pad=ceil(iw/2)*2:ceil(ih/2)*2",
            "-c:v",      "libx264",
            "-preset",   "fast",
            "-crf",      "23",
            "-pix_fmt",  "yuv420p",
            "-movflags", "+faststart",
            "-f",        "mp4"};
  return {"-filter_complex", "[0:v]split[a][b];[a]palettegen=stats_mode=full[p];[b][p]paletteuse",
          "-f", "gif"};
}

// Writes all of `bytes` to a pipe with SIGPIPE blocked on this thread (a
// stopped reader is then EPIPE, reported, instead of killing the
// process); a SIGPIPE raised meanwhile is consumed.
bool write_all(int fd, const std::uint8_t* bytes, std::size_t n) {
  sigset_t pipe_signal, old;
  sigemptyset(&pipe_signal);
  sigaddset(&pipe_signal, SIGPIPE);
  pthread_sigmask(SIG_BLOCK, &pipe_signal, &old);
  bool ok = true;
  while (n > 0) {
    const ssize_t w = ::write(fd, bytes, n);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      ok = false;
      break;
    }
    bytes += w;
    n -= static_cast<std::size_t>(w);
  }
  if (!ok) {
    const timespec zero{0, 0};
    sigtimedwait(&pipe_signal, nullptr, &zero);
  }
  pthread_sigmask(SIG_SETMASK, &old, nullptr);
  return ok;
}

}  // namespace

VideoFormat video_format(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (ext == ".mp4") return VideoFormat::mp4;
  if (ext == ".gif") return VideoFormat::gif;
  throw Error("the video file must end in .mp4 or .gif, got '" + path.string() + "'");
}

std::string find_ffmpeg() {
  if (const char* forced = std::getenv("POSA_FFMPEG"); forced != nullptr && *forced != '\0') {
    POSA_REQUIRE(executable(forced), std::string("POSA_FFMPEG names no executable: ") + forced);
    return forced;
  }
  const char* path = std::getenv("PATH");
  std::stringstream dirs(path == nullptr ? "" : path);
  for (std::string dir; std::getline(dirs, dir, ':');) {
    const std::filesystem::path candidate =
        std::filesystem::path(dir.empty() ? "." : dir) / "ffmpeg";
    if (executable(candidate)) return candidate.string();
  }
  throw Error(
      "ffmpeg is needed to write videos and is not on the PATH: install Debian's ffmpeg "
      "package (or set POSA_FFMPEG)");
}

VideoWriter::VideoWriter(const std::filesystem::path& out, int width, int height, double fps)
    : out_(out), width_(width), height_(height) {
  const VideoFormat format = video_format(out);
  POSA_REQUIRE(fps > 0.0 && fps <= 1000.0,
               "the frame rate must be in (0, 1000], got " + std::to_string(fps));
  const std::string ffmpeg = find_ffmpeg();
  const std::filesystem::path dir = out.parent_path().empty() ? "." : out.parent_path();
  POSA_REQUIRE(std::filesystem::is_directory(dir),
               "no directory " + dir.string() + " for the video " + out.string());
  // (append, not operator+: GCC 12 warns falsely of overlapping copies)
  const std::string hidden = std::string(".").append(out.filename().string());
  part_ = dir / std::string(hidden).append(".part");
  log_ = dir / std::string(hidden).append(".log");
  std::vector<std::string> args{
      ffmpeg,         "-nostdin",
      "-hide_banner", "-loglevel",
      "error",        "-y",
      "-f",           "rawvideo",
      "-pix_fmt",     "rgb24",
      "-s",           std::to_string(width) + "x" + std::to_string(height),
      "-framerate",   std::to_string(fps),
      "-i",           "pipe:0"};
  for (std::string& a : output_arguments(format)) args.push_back(std::move(a));
  args.push_back(part_.string());
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);

  int fds[2];
  POSA_REQUIRE(pipe2(fds, O_CLOEXEC) == 0,
               std::string("cannot make a pipe: ") + std::strerror(errno));
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, fds[0], 0);
  posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 2, log_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  const int spawned = posix_spawn(&pid_, ffmpeg.c_str(), &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  ::close(fds[0]);
  if (spawned != 0) {
    ::close(fds[1]);
    pid_ = -1;
    throw Error("cannot start " + ffmpeg + ": " + std::strerror(spawned));
  }
  pipe_ = fds[1];
}

VideoWriter::~VideoWriter() {
  abandon();
}

void VideoWriter::abandon() noexcept {
  if (pipe_ >= 0) ::close(pipe_);
  pipe_ = -1;
  if (pid_ > 0) {
    kill(pid_, SIGTERM);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
  }
  std::error_code ignored;
  if (!part_.empty()) std::filesystem::remove(part_, ignored);
  if (!log_.empty()) std::filesystem::remove(log_, ignored);
}

std::string VideoWriter::ffmpeg_message() const {
  std::ifstream in(log_);
  std::string line, last;
  while (std::getline(in, line))
    if (!line.empty()) last = line;
  return last.empty() ? "no message" : last;
}

void VideoWriter::write(const Frame& frame) {
  POSA_REQUIRE(pipe_ >= 0, "the video " + out_.string() + " is already closed");
  POSA_REQUIRE(frame.width == width_ && frame.height == height_ &&
                   frame.rgb.size() == static_cast<std::size_t>(3 * width_ * height_),
               "a " + std::to_string(frame.width) + "x" + std::to_string(frame.height) +
                   " frame for a " + std::to_string(width_) + "x" + std::to_string(height_) +
                   " video");
  if (!write_all(pipe_, frame.rgb.data(), frame.rgb.size())) {
    const std::string message = ffmpeg_message();
    abandon();
    throw Error("ffmpeg stopped while writing " + out_.string() + ": " + message);
  }
  ++frames_;
}

void VideoWriter::close() {
  POSA_REQUIRE(pipe_ >= 0, "the video " + out_.string() + " is already closed");
  POSA_REQUIRE(frames_ > 0, "no frames for the video " + out_.string());
  ::close(pipe_);
  pipe_ = -1;
  int status = 0;
  while (waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
  }
  pid_ = -1;
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    const std::string message = ffmpeg_message();
    abandon();
    throw Error("ffmpeg could not write " + out_.string() + ": " + message);
  }
  std::filesystem::rename(part_, out_);
  part_.clear();
  std::error_code ignored;
  std::filesystem::remove(log_, ignored);
  log_.clear();
}

}  // namespace posa::render
