#include "posa/io/tensorboard.hpp"

#include <unistd.h>

#include <array>
#include <chrono>
#include <cstring>

#include "posa/core/error.hpp"

namespace posa::io {
namespace {

using Bytes = std::vector<std::uint8_t>;

const std::array<std::uint32_t, 256>& crc_table() {
  static const std::array<std::uint32_t, 256> table = [] {
    std::array<std::uint32_t, 256> t{};
    for (std::uint32_t i = 0; i < 256; ++i) {
      std::uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1U) != 0 ? (c >> 1) ^ 0x82F63B78U : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  return table;
}

// Protocol buffer encoding: a field's key is (number << 3) | wire type.
void varint(Bytes& out, std::uint64_t v) {
  while (v >= 0x80) {
    out.push_back(static_cast<std::uint8_t>(v | 0x80));
    v >>= 7;
  }
  out.push_back(static_cast<std::uint8_t>(v));
}
void key(Bytes& out, int field, int wire) {
  varint(out, static_cast<std::uint64_t>(field) << 3 | static_cast<std::uint64_t>(wire));
}
template <class T>
void fixed(Bytes& out, int field, T v) {
  key(out, field, sizeof(T) == 8 ? 1 : 5);
  std::uint8_t raw[sizeof(T)];
  std::memcpy(raw, &v, sizeof(T));  // little endian, as the wire format
  out.insert(out.end(), raw, raw + sizeof(T));
}
void bytes_field(Bytes& out, int field, const void* data, std::size_t n) {
  key(out, field, 2);
  varint(out, n);
  const auto* p = static_cast<const std::uint8_t*>(data);
  out.insert(out.end(), p, p + n);
}
void message(Bytes& out, int field, const Bytes& m) {
  bytes_field(out, field, m.data(), m.size());
}
void string_field(Bytes& out, int field, const std::string& s) {
  bytes_field(out, field, s.data(), s.size());
}

Bytes event_header(long step) {
  Bytes e;
  const double now =
      std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  fixed(e, 1, now);
  key(e, 2, 0);
  varint(e, static_cast<std::uint64_t>(step));
  return e;
}

Bytes summary_of(const Bytes& value) {
  Bytes summary;
  message(summary, 1, value);
  return summary;
}

std::string host_name() {
  char name[256] = "localhost";
  ::gethostname(name, sizeof name - 1);
  return name;
}

}  // namespace

std::uint32_t crc32c(const std::uint8_t* data, std::size_t n) {
  std::uint32_t c = 0xFFFFFFFFU;
  for (std::size_t i = 0; i < n; ++i) c = crc_table()[(c ^ data[i]) & 0xFFU] ^ (c >> 8);
  return c ^ 0xFFFFFFFFU;
}

std::uint32_t masked_crc32c(const std::uint8_t* data, std::size_t n) {
  const std::uint32_t c = crc32c(data, n);
  return ((c >> 15) | (c << 17)) + 0xa282ead8U;
}

EventWriter::EventWriter(const std::filesystem::path& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  const auto secs = std::chrono::duration_cast<std::chrono::seconds>(
                        std::chrono::system_clock::now().time_since_epoch())
                        .count();
  path_ = dir / ("events.out.tfevents." + std::to_string(secs) + "." + host_name() + "." +
                 std::to_string(::getpid()));
  file_ = std::fopen(path_.c_str(), "wb");
  POSA_REQUIRE(file_ != nullptr, "cannot write the TensorBoard file " + path_.string());
  Bytes first = event_header(0);
  string_field(first, 3, "brain.Event:2");
  write_event(first);
}

EventWriter::~EventWriter() {
  if (file_ != nullptr) std::fclose(file_);
}

void EventWriter::scalar(const std::string& tag, double value, long step) {
  Bytes v;
  string_field(v, 1, tag);
  fixed(v, 2, static_cast<float>(value));
  Bytes e = event_header(step);
  message(e, 5, summary_of(v));
  write_event(e);
}

void EventWriter::text(const std::string& tag, const std::string& text, long step) {
  Bytes plugin, metadata, tensor, v;
  string_field(plugin, 1, "text");
  message(metadata, 1, plugin);
  key(tensor, 1, 0);
  varint(tensor, 7);  // DT_STRING
  string_field(tensor, 8, text);
  string_field(v, 1, tag);
  message(v, 8, tensor);
  message(v, 9, metadata);
  Bytes e = event_header(step);
  message(e, 5, summary_of(v));
  write_event(e);
}

void EventWriter::write_event(const Bytes& event) {
  Bytes record;
  const std::uint64_t n = event.size();
  std::uint8_t len[8];
  std::memcpy(len, &n, 8);
  record.insert(record.end(), len, len + 8);
  const std::uint32_t len_crc = masked_crc32c(len, 8);
  const std::uint32_t data_crc = masked_crc32c(event.data(), event.size());
  std::uint8_t crc[4];
  std::memcpy(crc, &len_crc, 4);
  record.insert(record.end(), crc, crc + 4);
  record.insert(record.end(), event.begin(), event.end());
  std::memcpy(crc, &data_crc, 4);
  record.insert(record.end(), crc, crc + 4);
  POSA_REQUIRE(std::fwrite(record.data(), 1, record.size(), file_) == record.size() &&
                   std::fflush(file_) == 0,
               "cannot write the TensorBoard file " + path_.string());
}

}  // namespace posa::io
