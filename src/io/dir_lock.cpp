#include "posa/io/dir_lock.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <string>

#include "posa/core/error.hpp"

namespace posa::io {

namespace {

// The holder's PID as written in the lock file by its holder.
std::string holder_of(int fd) {
  char pid[32] = "";
  const ssize_t n = ::pread(fd, pid, sizeof pid - 1, 0);
  return n > 0 ? "process " + std::string(pid, static_cast<size_t>(n)) : "another process";
}

}  // namespace

DirectoryLock::DirectoryLock(const std::filesystem::path& dir) {
  std::filesystem::create_directories(dir);
  const auto path = dir / ".lock";
  // Not inherited by children (posa compare forks its runs).
  fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  POSA_REQUIRE(fd_ >= 0, "cannot open " + path.string() + ": " + std::strerror(errno));
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    const std::string holder = holder_of(fd_);
    ::close(fd_);
    fd_ = -1;
    throw Error(
        dir.string() + " is being written by " + holder +
        " (one writer per run directory): wait for it, stop it or choose another directory");
  }
  const std::string mine = std::to_string(::getpid());
  if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, mine.data(), mine.size(), 0) < 0) {
    // The lock holds without the PID; a second writer's error then says less.
  }
}

std::string DirectoryLock::holder(const std::filesystem::path& dir) {
  const int fd = ::open((dir / ".lock").c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return "";  // never locked
  std::string who;
  if (::flock(fd, LOCK_SH | LOCK_NB) != 0) who = holder_of(fd);
  ::close(fd);  // releases a lock taken here
  return who;
}

DirectoryLock::~DirectoryLock() {
  if (fd_ >= 0) ::close(fd_);  // releases the lock
}

}  // namespace posa::io
