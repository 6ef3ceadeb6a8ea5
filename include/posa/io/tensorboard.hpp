#pragma once
// TensorBoard's event files (DIR/tb/events.out.tfevents.<time>.<host>),
// written without TensorFlow or protobuf.
//
// A file is a sequence of records, each
//   uint64 length (little endian) | uint32 masked_crc32c(length bytes)
//   | data[length] | uint32 masked_crc32c(data)
// with masked_crc32c(x) = ((c >> 15) | (c << 17)) + 0xa282ead8 and c the
// CRC-32C (Castagnoli) of x. Each record's data is an Event protocol
// buffer; the fields written here:
//   Event   { double wall_time = 1; int64 step = 2; string file_version = 3;
//             Summary summary = 5; }
//   Summary { repeated Value value = 1; }
//   Value   { string tag = 1; float simple_value = 2;
//             TensorProto tensor = 8; SummaryMetadata metadata = 9; }
//   SummaryMetadata { PluginData plugin_data = 1; }  PluginData { string plugin_name = 1; }
//   TensorProto { int32 dtype = 1 (7: string); bytes string_val = 8; }
// The first record says file_version "brain.Event:2". Scalars are
// simple_value; text is a rank-0 string tensor for the "text" plugin.
// Every record is flushed as it is written, so a run that dies leaves at
// most a truncated last record, which TensorBoard's reader skips.

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

namespace posa::io {

// CRC-32C (Castagnoli polynomial, reflected 0x82F63B78) and its masked form.
std::uint32_t crc32c(const std::uint8_t* data, std::size_t n);
std::uint32_t masked_crc32c(const std::uint8_t* data, std::size_t n);

class EventWriter {
 public:
  // Creates `dir` and a new event file in it (an Error naming it if it
  // cannot).
  explicit EventWriter(const std::filesystem::path& dir);
  ~EventWriter();
  EventWriter(const EventWriter&) = delete;
  EventWriter& operator=(const EventWriter&) = delete;

  void scalar(const std::string& tag, double value, long step);
  void text(const std::string& tag, const std::string& text, long step);
  [[nodiscard]] const std::filesystem::path& path() const { return path_; }

 private:
  void write_event(const std::vector<std::uint8_t>& event);

  std::filesystem::path path_;
  std::FILE* file_ = nullptr;
};

}  // namespace posa::io
