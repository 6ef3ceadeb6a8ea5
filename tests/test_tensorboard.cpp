// TensorBoard's event-file framing (posa/io/tensorboard.hpp): CRC-32C
// against the published check values, and records that frame themselves.
// python/tests/test_tensorboard.py reads a run's file back with a reader of
// its own, written from the format's description.

#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <iterator>
#include <string>

#include "cli_runner.hpp"
#include "posa/core/error.hpp"
#include "posa/io/tensorboard.hpp"

namespace posa {
namespace {

std::uint32_t crc_of(const std::string& s) {
  return io::crc32c(reinterpret_cast<const std::uint8_t*>(s.data()), s.size());
}

TEST(Crc32c, PublishedCheckValues) {
  // The standard check value of CRC-32C, and RFC 3720 (iSCSI) appendix B.4.
  EXPECT_EQ(crc_of("123456789"), 0xE3069283U);
  EXPECT_EQ(crc_of(std::string(32, '\0')), 0x8A9136AAU);
  EXPECT_EQ(crc_of(std::string(32, '\xFF')), 0x62A8AB43U);
  std::string ascending;
  for (int i = 0; i < 32; ++i) ascending += static_cast<char>(i);
  EXPECT_EQ(crc_of(ascending), 0x46DD794EU);
}

TEST(EventWriter, RecordsFrameThemselves) {
  const auto dir = testing::fresh_dir("tb-frames");
  std::filesystem::path path;
  {
    io::EventWriter w(dir);
    w.scalar("loss", 0.5, 10);
    w.text("config", "hello", 0);
    path = w.path();
  }
  EXPECT_EQ(path.filename().string().rfind("events.out.tfevents.", 0), 0U);
  std::ifstream in(path, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::size_t at = 0;
  int records = 0;
  while (at < bytes.size()) {
    ASSERT_LE(at + 12, bytes.size());
    std::uint64_t n = 0;
    std::uint32_t len_crc = 0, data_crc = 0;
    std::memcpy(&n, bytes.data() + at, 8);
    std::memcpy(&len_crc, bytes.data() + at + 8, 4);
    const auto* base = reinterpret_cast<const std::uint8_t*>(bytes.data());
    EXPECT_EQ(len_crc, io::masked_crc32c(base + at, 8));
    ASSERT_LE(at + 12 + n + 4, bytes.size());
    std::memcpy(&data_crc, bytes.data() + at + 12 + n, 4);
    EXPECT_EQ(data_crc, io::masked_crc32c(base + at + 12, n));
    at += 12 + n + 4;
    ++records;
  }
  EXPECT_EQ(records, 3);  // file_version, scalar, text
  EXPECT_NE(bytes.find("brain.Event:2"), std::string::npos);
  std::filesystem::remove_all(dir);
}

TEST(EventWriter, AnUnwritableDirectoryIsAnError) {
  EXPECT_THROW(io::EventWriter("/proc/no/such/dir"), posa::Error);
}

}  // namespace
}  // namespace posa
