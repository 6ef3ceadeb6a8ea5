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
#include <functional>
#include <map>
#include <span>
#include <string>
#include <vector>

namespace posa::io {

inline constexpr std::uint32_t kCheckpointVersion = 1;

class Checkpoint {
 public:
  void set(const std::string& name, std::vector<std::uint8_t> data);
  [[nodiscard]] bool has(const std::string& name) const;
  // Moves the section's bytes out (empty if there is none), leaving no
  // section of that name: for reusing its memory.
  std::vector<std::uint8_t> take(const std::string& name);
  // The section's bytes; an Error naming the section if it is missing.
  [[nodiscard]] const std::vector<std::uint8_t>& get(const std::string& name) const;
  [[nodiscard]] const std::map<std::string, std::vector<std::uint8_t>>& sections() const {
    return sections_;
  }

  [[nodiscard]] std::vector<std::uint8_t> encode() const;
  // Decodes a whole file's bytes; `source` names it in error messages.
  static Checkpoint decode(const std::vector<std::uint8_t>& file, const std::string& source);

  // Streams the file's parts to disk without encoding it whole first: at
  // m = 1000 a checkpoint holds about 150 MB, and the copies of encode()
  // (sections into one payload, the payload into the file) and their page
  // faults were most of its cost. On PointMass-n500 (10 iterations of
  // asdg, 2 threads) a checkpoint took 2.7 s, and 1.1 s once written this
  // way and with ByteWriter::put_matrix copying no plain matrix (52.5 s
  // and 36.2 s with a checkpoint each iteration, 25.6 s without).
  void write(const std::filesystem::path& path) const;
  static Checkpoint read(const std::filesystem::path& path);

 private:
  // The file as encode() lays it out, in parts that point into the
  // sections: header, payload (the section count, then per section its
  // name and size, and its bytes), trailer (FNV-1a of the payload).
  struct Pieces {
    explicit Pieces(const Checkpoint& ck);  // the trailer zero
    [[nodiscard]] std::uint64_t payload_checksum() const;
    void set_checksum(std::uint64_t checksum);  // into the trailer
    std::vector<std::uint8_t> header, trailer;
    std::vector<std::vector<std::uint8_t>> prefixes;
    std::vector<std::span<const std::uint8_t>> parts;
  };
  std::map<std::string, std::vector<std::uint8_t>> sections_;
};

// FNV-1a, 64 bits; `h` carries a hash over earlier bytes on.
std::uint64_t fnv1a64(const std::uint8_t* data, std::size_t size,
                      std::uint64_t h = 0xcbf29ce484222325ULL);

// Writes `bytes` to `path` atomically (temporary file, fsync, rename).
void write_file_atomic(const std::filesystem::path& path, const std::vector<std::uint8_t>& bytes);
// The same for a file given as parts, written one after the other;
// `before_last`, if given, runs before the last part is written (and may
// change its bytes).
void write_parts_atomic(const std::filesystem::path& path,
                        const std::vector<std::span<const std::uint8_t>>& parts,
                        const std::function<void()>& before_last = {});
std::vector<std::uint8_t> read_file(const std::filesystem::path& path);

// Fault injection, for the tests of what a full disk leaves behind: with
// POSA_FAIL_WRITE=N in the environment, the N-th file write of the process
// (counting write_file_atomic and write_parts_atomic calls and log rows) is to fail part way, as
// on a full disk (ENOSPC). Without the variable, never.
bool injected_write_failure();

}  // namespace posa::io
