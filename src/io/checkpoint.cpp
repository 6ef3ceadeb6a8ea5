#include "posa/io/checkpoint.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <span>
#include <thread>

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

std::uint64_t fnv1a64(const std::uint8_t* data, std::size_t size, std::uint64_t h) {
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

std::vector<std::uint8_t> Checkpoint::take(const std::string& name) {
  auto node = sections_.extract(name);
  return node.empty() ? std::vector<std::uint8_t>() : std::move(node.mapped());
}

const std::vector<std::uint8_t>& Checkpoint::get(const std::string& name) const {
  auto it = sections_.find(name);
  POSA_REQUIRE(it != sections_.end(), "checkpoint has no section '" + name + "'");
  return it->second;
}

Checkpoint::Pieces::Pieces(const Checkpoint& ck) {
  // One prefix per section: the name and the section's size.
  prefixes.reserve(ck.sections_.size() + 1);
  ByteWriter count;
  count.put<std::uint64_t>(ck.sections_.size());
  prefixes.push_back(count.take());
  std::uint64_t payload_size = prefixes[0].size();
  for (const auto& [name, data] : ck.sections_) {
    ByteWriter prefix;
    prefix.put_string(name);
    prefix.put<std::uint64_t>(data.size());
    prefixes.push_back(prefix.take());
    payload_size += prefixes.back().size() + data.size();
  }
  ByteWriter head;
  for (char c : kMagic) head.put(c);
  head.put<std::uint32_t>(kCheckpointVersion);
  head.put<std::uint64_t>(payload_size);
  header = head.take();
  parts.push_back(header);
  parts.push_back(prefixes[0]);
  std::size_t k = 1;
  for (const auto& [name, data] : ck.sections_) {
    parts.push_back(prefixes[k++]);
    parts.push_back(data);
  }
  trailer.assign(kTrailerSize, 0);
  parts.push_back(trailer);
}

std::uint64_t Checkpoint::Pieces::payload_checksum() const {
  std::uint64_t hash = fnv1a64(nullptr, 0);
  for (std::size_t i = 1; i + 1 < parts.size(); ++i)
    hash = fnv1a64(parts[i].data(), parts[i].size(), hash);
  return hash;
}

void Checkpoint::Pieces::set_checksum(std::uint64_t checksum) {
  ByteWriter tail;
  tail.put<std::uint64_t>(checksum);
  std::memcpy(trailer.data(), tail.bytes().data(), kTrailerSize);
}

std::vector<std::uint8_t> Checkpoint::encode() const {
  Pieces pieces(*this);
  pieces.set_checksum(pieces.payload_checksum());
  std::size_t size = 0;
  for (const auto& part : pieces.parts) size += part.size();
  std::vector<std::uint8_t> out;
  out.reserve(size);
  for (const auto& part : pieces.parts) out.insert(out.end(), part.begin(), part.end());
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
  Pieces pieces(*this);
  // The checksum is the trailer, the last part: a thread of its own
  // computes it while the parts before it are written (one byte at a time,
  // FNV-1a takes 0.19 s over 150 MB). The thread only reads the parts, and
  // is joined before they go, however the write ends.
  std::uint64_t checksum = 0;
  std::jthread hasher([&] { checksum = pieces.payload_checksum(); });
  write_parts_atomic(path, pieces.parts, [&] {
    hasher.join();
    pieces.set_checksum(checksum);
  });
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
  write_parts_atomic(path, {std::span<const std::uint8_t>(bytes)});
}

void write_parts_atomic(const std::filesystem::path& path,
                        const std::vector<std::span<const std::uint8_t>>& parts,
                        const std::function<void()>& before_last) {
  const std::filesystem::path tmp = path.string() + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  POSA_REQUIRE(fd >= 0, "cannot write " + tmp.string() + ": " + errno_text());
  // An injected failure writes half the bytes, then fails as a full disk would.
  const bool inject = injected_write_failure();
  std::size_t total = 0;
  for (const auto& part : parts) total += part.size();
  std::size_t left = inject ? total / 2 : total;
  const auto fail = [&](const std::string& err) {
    ::close(fd);
    ::unlink(tmp.c_str());
    throw Error("cannot write " + path.string() + ": " + err + kIntact);
  };
  for (std::size_t p = 0; p < parts.size(); ++p) {
    if (p + 1 == parts.size() && before_last) before_last();
    const auto& part = parts[p];
    std::size_t done = 0;
    const std::size_t end = std::min(part.size(), left);
    while (done < end) {
      const ssize_t n = ::write(fd, part.data() + done, end - done);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) fail(errno_text());
      done += static_cast<std::size_t>(n);
    }
    left -= end;
  }
  if (inject) {
    errno = ENOSPC;
    fail(errno_text());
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
  // A directory opens as a stream whose size reads as huge (bad_alloc).
  std::error_code ec;
  POSA_REQUIRE(!std::filesystem::is_directory(path, ec),
               path.string() + " is a directory, not a file");
  std::ifstream in(path, std::ios::binary);
  POSA_REQUIRE(static_cast<bool>(in), "cannot open " + path.string() + ": " + errno_text());
  // Read whole: byte by byte through stream iterators a 150 MB checkpoint
  // took about a second.
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  POSA_REQUIRE(size >= 0, "cannot read " + path.string());
  in.seekg(0, std::ios::beg);
  std::vector<std::uint8_t> bytes(static_cast<std::size_t>(size));
  in.read(reinterpret_cast<char*>(bytes.data()), size);
  POSA_REQUIRE(!in.bad() && in.gcount() == size, "cannot read " + path.string());
  return bytes;
}

}  // namespace posa::io
