#pragma once
// The checkpoint container: named binary sections in one file.
//
// Layout (little-endian):
//   8 bytes  magic "POSACKPT"
//   u32      format version
//   u64      payload size in bytes
//   payload  u64 section count, then per section: name (u64 length + bytes),
//            data (u64 length + bytes)
//   u64      FNV-1a 64 checksum of the payload
//
// Files are written to a temporary name in the same directory, flushed to
// disk and renamed over the target, so a crash leaves either the old or the
// new checkpoint, never a partial one.

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

namespace posa::io {

inline constexpr std::uint32_t kCheckpointVersion = 1;

class Checkpoint {
 public:
  void set(const std::string& name, std::vector<std::uint8_t> data);
  [[nodiscard]] bool has(const std::string& name) const;
  // The section's bytes; an Error naming the section if it is missing.
  [[nodiscard]] const std::vector<std::uint8_t>& get(const std::string& name) const;
  [[nodiscard]] const std::map<std::string, std::vector<std::uint8_t>>& sections() const {
    return sections_;
  }

  [[nodiscard]] std::vector<std::uint8_t> encode() const;
  // Decodes a whole file's bytes; `source` names it in error messages.
  static Checkpoint decode(const std::vector<std::uint8_t>& file, const std::string& source);

  void write(const std::filesystem::path& path) const;
  static Checkpoint read(const std::filesystem::path& path);

 private:
  std::map<std::string, std::vector<std::uint8_t>> sections_;
};

std::uint64_t fnv1a64(const std::uint8_t* data, std::size_t size);

// Writes `bytes` to `path` atomically (temporary file, fsync, rename).
void write_file_atomic(const std::filesystem::path& path, const std::vector<std::uint8_t>& bytes);
std::vector<std::uint8_t> read_file(const std::filesystem::path& path);

// Fault injection, for the tests of what a full disk leaves behind: with
// POSA_FAIL_WRITE=N in the environment, the N-th file write of the process
// (counting write_file_atomic calls and log rows) is to fail part way, as
// on a full disk (ENOSPC). Without the variable, never.
bool injected_write_failure();

}  // namespace posa::io
