#pragma once
// One writer per run directory: an advisory lock (flock) on DIR/.lock,
// held for the lifetime of the object and released by the kernel when the
// process ends, however it ends. The file holds the holder's PID, which a
// second writer's error names.

#include <filesystem>
#include <string>

namespace posa::io {

class DirectoryLock {
 public:
  // Creates `dir` if needed and takes its lock; an Error naming the
  // directory and the holder's PID when another writer has it.
  explicit DirectoryLock(const std::filesystem::path& dir);
  ~DirectoryLock();
  // Who holds dir's lock ("process 1234", "another process"), or "" when
  // no one does. Takes the lock for an instant to find out, so a writer
  // starting at that very instant may be refused.
  static std::string holder(const std::filesystem::path& dir);
  DirectoryLock(const DirectoryLock&) = delete;
  DirectoryLock& operator=(const DirectoryLock&) = delete;

 private:
  int fd_ = -1;
};

}  // namespace posa::io
