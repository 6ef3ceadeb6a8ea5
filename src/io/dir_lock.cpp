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

// The holder's PID as written in the lock file by its holder ("" before it is).
std::string pid_in(int fd) {
  char pid[32] = "";
  const ssize_t n = ::pread(fd, pid, sizeof pid - 1, 0);
  return n > 0 ? std::string(pid, static_cast<size_t>(n)) : "";
}

// "process 1234", or "another process" when the PID is not written yet.
std::string holder_named(const std::string& pid) {
  return pid.empty() ? "another process" : "process " + pid;
}

std::string holder_of(int fd) {
  return holder_named(pid_in(fd));
}

// Takes the lock on fd, or returns the holder's PID. A holder writes its PID
// just after it takes the lock, so a writer arriving in between finds the
// file empty: it looks again for up to 200 ms, and takes the lock if it was
// released meanwhile.
bool take_or_find_holder(int fd, std::string& pid) {
  for (int attempt = 0; attempt < 40; ++attempt) {
    if (::flock(fd, LOCK_EX | LOCK_NB) == 0) return true;
    pid = pid_in(fd);
    if (!pid.empty()) return false;
    ::usleep(5000);
  }
  return false;
}

}  // namespace

DirectoryLock::DirectoryLock(const std::filesystem::path& dir) {
  std::filesystem::create_directories(dir);
  const auto path = dir / ".lock";
  // Not inherited by children (posa compare forks its runs).
  fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  POSA_REQUIRE(fd_ >= 0, "cannot open " + path.string() + ": " + std::strerror(errno));
  std::string pid;
  if (!take_or_find_holder(fd_, pid)) {
    ::close(fd_);
    fd_ = -1;
    throw Error(
        dir.string() + " is being written by " + holder_named(pid) +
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
  if (fd_ < 0) return;
  // The PID goes with the lock, so a later writer does not name a process
  // that no longer holds it.
  if (::ftruncate(fd_, 0) != 0) {
  }
  ::close(fd_);  // releases the lock
}

}  // namespace posa::io
