#include "posa/io/checkpoint.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>

#include "posa/core/error.hpp"
#include "posa/io/bytes.hpp"

namespace posa::io {
namespace {

constexpr char kMagic[8] = {'P', 'O', 'S', 'A', 'C', 'K', 'P', 'T'};
constexpr std::size_t kHeaderSize = 8 + 4 + 8;
constexpr std::size_t kTrailerSize = 8;

// What a failed atomic write leaves: the file as it was.
constexpr const char* kIntact = " (the file as it was is intact)";

std::string errno_text() {
  return std::strerror(errno);
}

}  // namespace

std::uint64_t fnv1a64(const std::uint8_t* data, std::size_t size) {
  std::uint64_t h = 0xcbf29ce484222325ULL;
  for (std::size_t i = 0; i < size; ++i) {
    h ^= data[i];
    h *= 0x100000001b3ULL;
  }
  return h;
}

void Checkpoint::set(const std::string& name, std::vector<std::uint8_t> data) {
  sections_[name] = std::move(data);
}

bool Checkpoint::has(const std::string& name) const {
  return sections_.count(name) != 0;
}

const std::vector<std::uint8_t>& Checkpoint::get(const std::string& name) const {
  auto it = sections_.find(name);
  POSA_REQUIRE(it != sections_.end(), "checkpoint has no section '" + name + "'");
  return it->second;
}

std::vector<std::uint8_t> Checkpoint::encode() const {
  ByteWriter payload;
  payload.put<std::uint64_t>(sections_.size());
  for (const auto& [name, data] : sections_) {
    payload.put_string(name);
    payload.put_array(data.data(), data.size());
  }
  const auto& p = payload.bytes();
  ByteWriter file;
  for (char c : kMagic) file.put(c);
  file.put<std::uint32_t>(kCheckpointVersion);
  file.put<std::uint64_t>(p.size());
  std::vector<std::uint8_t> out = file.take();
  out.insert(out.end(), p.begin(), p.end());
  ByteWriter trailer;
  trailer.put<std::uint64_t>(fnv1a64(p.data(), p.size()));
  out.insert(out.end(), trailer.bytes().begin(), trailer.bytes().end());
  return out;
}

Checkpoint Checkpoint::decode(const std::vector<std::uint8_t>& file, const std::string& source) {
  POSA_REQUIRE(
      file.size() >= kHeaderSize + kTrailerSize,
      source + " is not a posa checkpoint (too short: " + std::to_string(file.size()) + " bytes)");
  POSA_REQUIRE(std::memcmp(file.data(), kMagic, sizeof kMagic) == 0,
               source + " is not a posa checkpoint (bad magic)");
  ByteReader header(file.data() + 8, kHeaderSize - 8, source);
  const auto version = header.get<std::uint32_t>();
  POSA_REQUIRE(version == kCheckpointVersion,
               source + " has checkpoint format version " + std::to_string(version) +
                   "; this posa reads version " + std::to_string(kCheckpointVersion));
  const auto payload_size = header.get<std::uint64_t>();
  POSA_REQUIRE(payload_size == file.size() - kHeaderSize - kTrailerSize,
               source + " is truncated or has trailing data (payload size " +
                   std::to_string(payload_size) + " does not match the file size " +
                   std::to_string(file.size()) + ")");
  const std::uint8_t* payload = file.data() + kHeaderSize;
  ByteReader trailer(payload + payload_size, kTrailerSize, source);
  POSA_REQUIRE(trailer.get<std::uint64_t>() == fnv1a64(payload, payload_size),
               source + " is corrupted (checksum mismatch)");

  ByteReader in(payload, payload_size, source);
  Checkpoint ck;
  const auto count = in.get<std::uint64_t>();
  for (std::uint64_t i = 0; i < count; ++i) {
    std::string name = in.get_string();
    ck.sections_[name] = in.get_array<std::uint8_t>();
  }
  in.expect_end();
  return ck;
}

void Checkpoint::write(const std::filesystem::path& path) const {
  write_file_atomic(path, encode());
}

Checkpoint Checkpoint::read(const std::filesystem::path& path) {
  return decode(read_file(path), path.string());
}

bool injected_write_failure() {
  static const long fail_at = [] {
    const char* n = std::getenv("POSA_FAIL_WRITE");
    return n != nullptr ? std::atol(n) : 0L;
  }();
  static std::atomic<long> writes{0};
  return fail_at > 0 && ++writes == fail_at;
}

void write_file_atomic(const std::filesystem::path& path, const std::vector<std::uint8_t>& bytes) {
  const std::filesystem::path tmp = path.string() + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  POSA_REQUIRE(fd >= 0, "cannot write " + tmp.string() + ": " + errno_text());
  // An injected failure writes half the bytes, then fails as a full disk would.
  const bool inject = injected_write_failure();
  const std::size_t end = inject ? bytes.size() / 2 : bytes.size();
  std::size_t done = 0;
  while (done < end || inject) {
    ssize_t n = -1;
    if (done < end) {
      n = ::write(fd, bytes.data() + done, end - done);
    } else {
      errno = ENOSPC;
    }
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const std::string err = errno_text();
      ::close(fd);
      ::unlink(tmp.c_str());
      throw Error("cannot write " + path.string() + ": " + err + kIntact);
    }
    done += static_cast<std::size_t>(n);
  }
  const bool synced = ::fsync(fd) == 0;
  const std::string sync_err = synced ? "" : errno_text();
  const bool closed = ::close(fd) == 0;
  if (!synced || !closed) {
    const std::string err = synced ? errno_text() : sync_err;
    ::unlink(tmp.c_str());
    throw Error("cannot write " + path.string() + ": " + err + kIntact);
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string err = errno_text();
    ::unlink(tmp.c_str());
    throw Error("cannot rename " + tmp.string() + " to " + path.string() + ": " + err);
  }
  // The rename is durable only once the directory entry is on disk too.
  const std::filesystem::path dir =
      path.has_parent_path() ? path.parent_path() : std::filesystem::path(".");
  const int dir_fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir_fd >= 0) {
    ::fsync(dir_fd);
    ::close(dir_fd);
  }
}

std::vector<std::uint8_t> read_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  POSA_REQUIRE(static_cast<bool>(in), "cannot open " + path.string() + ": " + errno_text());
  std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(in)),
                                  std::istreambuf_iterator<char>());
  POSA_REQUIRE(!in.bad(), "cannot read " + path.string());
  return bytes;
}

}  // namespace posa::io
