// Tests of posa/io: the checkpoint container (encoding, atomic files,
// corruption detection) and the bounds checks of ByteReader.

#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "posa/core/error.hpp"
#include "posa/io/bytes.hpp"
#include "posa/io/checkpoint.hpp"

namespace posa::io {
namespace {

namespace fs = std::filesystem;
using Bytes = std::vector<std::uint8_t>;

// Runs `f`, which must throw posa::Error, and returns the message.
template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  ADD_FAILURE() << "no posa::Error thrown";
  return "";
}

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

Checkpoint sample_checkpoint() {
  Checkpoint ck;
  ck.set("policy", {1, 2, 3, 4, 5});
  ck.set("empty", {});
  ck.set("zeros", Bytes(64, 0));
  Bytes all(256);
  for (int i = 0; i < 256; ++i) all[static_cast<size_t>(i)] = static_cast<std::uint8_t>(i);
  ck.set("all bytes", all);
  ck.set(std::string("nul\0name", 8), {0, 0, 0xff});
  return ck;
}

// A fresh directory under the system temporary directory, removed at the end.
class CheckpointFile : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string name = "posa-test-";
    name += info->name();
    name += '-';
    name += std::to_string(std::random_device{}());
    dir_ = fs::temp_directory_path() / name;
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  fs::path dir_;
};

TEST(Checkpoint, EncodeDecodeRoundTrip) {
  const Checkpoint ck = sample_checkpoint();
  const Bytes file = ck.encode();
  const Checkpoint back = Checkpoint::decode(file, "memory");
  EXPECT_EQ(back.sections(), ck.sections());
  EXPECT_EQ(back.sections().size(), 5u);
  EXPECT_TRUE(back.has("empty"));
  EXPECT_TRUE(back.get("empty").empty());
  EXPECT_EQ(back.get("zeros"), Bytes(64, 0));
  EXPECT_EQ(back.get(std::string("nul\0name", 8)), (Bytes{0, 0, 0xff}));
  EXPECT_FALSE(back.has("nul"));
  // Encoding is deterministic.
  EXPECT_EQ(back.encode(), file);

  // An empty checkpoint is valid too.
  EXPECT_TRUE(Checkpoint::decode(Checkpoint().encode(), "memory").sections().empty());
}

TEST(Checkpoint, LayoutMatchesTheDocumentedFormat) {
  Checkpoint ck;
  ck.set("ab", {7});
  const Bytes file = ck.encode();
  // magic, u32 version, u64 payload size, payload, u64 checksum.
  const std::size_t payload = 8 + (8 + 2) + (8 + 1);
  ASSERT_EQ(file.size(), 8 + 4 + 8 + payload + 8);
  EXPECT_EQ(std::string(file.begin(), file.begin() + 8), "POSACKPT");
  ByteReader header(file.data() + 8, 12, "header");
  EXPECT_EQ(header.get<std::uint32_t>(), kCheckpointVersion);
  EXPECT_EQ(header.get<std::uint64_t>(), payload);
  ByteReader trailer(file.data() + file.size() - 8, 8, "trailer");
  EXPECT_EQ(trailer.get<std::uint64_t>(), fnv1a64(file.data() + 20, payload));
}

TEST(Checkpoint, Fnv1aMatchesPublishedValues) {
  EXPECT_EQ(fnv1a64(nullptr, 0), 0xcbf29ce484222325ULL);
  const std::string a = "a", foobar = "foobar";
  EXPECT_EQ(fnv1a64(reinterpret_cast<const std::uint8_t*>(a.data()), a.size()),
            0xaf63dc4c8601ec8cULL);
  EXPECT_EQ(fnv1a64(reinterpret_cast<const std::uint8_t*>(foobar.data()), foobar.size()),
            0x85944171f73967e8ULL);
  // Carried on over parts, as Checkpoint::write hashes the payload.
  const auto* bytes = reinterpret_cast<const std::uint8_t*>(foobar.data());
  EXPECT_EQ(fnv1a64(bytes + 3, 3, fnv1a64(bytes, 3)), 0x85944171f73967e8ULL);
}

TEST(Checkpoint, MissingSectionNamesTheSection) {
  const Checkpoint ck = sample_checkpoint();
  const std::string what = error_of([&] { (void)ck.get("optimizer"); });
  EXPECT_TRUE(contains(what, "'optimizer'")) << what;
  EXPECT_FALSE(ck.has("optimizer"));
}

TEST(Checkpoint, SetReplacesASection) {
  Checkpoint ck;
  ck.set("a", {1});
  ck.set("a", {2, 3});
  EXPECT_EQ(ck.sections().size(), 1u);
  EXPECT_EQ(ck.get("a"), (Bytes{2, 3}));
}

TEST(Checkpoint, EveryTruncationIsRejected) {
  const Bytes file = sample_checkpoint().encode();
  for (std::size_t n = 0; n < file.size(); ++n) {
    const Bytes cut(file.begin(), file.begin() + static_cast<long>(n));
    const std::string what = error_of([&] { Checkpoint::decode(cut, "run/ck.posa"); });
    EXPECT_TRUE(contains(what, "run/ck.posa")) << n << ": " << what;
  }
  // Trailing data is rejected as well.
  Bytes longer = file;
  longer.push_back(0);
  EXPECT_TRUE(contains(error_of([&] { Checkpoint::decode(longer, "x"); }), "trailing data"));
}

TEST(Checkpoint, EverySingleByteFlipIsRejected) {
  const Bytes file = sample_checkpoint().encode();
  for (std::size_t i = 0; i < file.size(); ++i) {
    Bytes bad = file;
    bad[i] ^= 0x01;
    const std::string what = error_of([&] { Checkpoint::decode(bad, "ck.posa"); });
    EXPECT_TRUE(contains(what, "ck.posa")) << i << ": " << what;
    if (i >= 20 && i < file.size() - 8) {
      EXPECT_TRUE(contains(what, "checksum")) << "payload byte " << i << ": " << what;
    }
  }
  EXPECT_NO_THROW(Checkpoint::decode(file, "ck.posa"));
}

TEST(Checkpoint, CorruptPayloadWithMatchingChecksumIsStillRejected) {
  // A payload whose section count exceeds the data, with a correct checksum
  // (so only the structural checks can catch it).
  ByteWriter payload;
  payload.put<std::uint64_t>(3);
  payload.put_string("only one");
  payload.put_array<std::uint8_t>(nullptr, 0);
  const Bytes& p = payload.bytes();
  ByteWriter file;
  for (char c : std::string("POSACKPT")) file.put(c);
  file.put<std::uint32_t>(kCheckpointVersion);
  file.put<std::uint64_t>(p.size());
  Bytes bytes = file.take();
  bytes.insert(bytes.end(), p.begin(), p.end());
  ByteWriter trailer;
  trailer.put<std::uint64_t>(fnv1a64(p.data(), p.size()));
  bytes.insert(bytes.end(), trailer.bytes().begin(), trailer.bytes().end());
  EXPECT_TRUE(contains(error_of([&] { Checkpoint::decode(bytes, "forged.posa"); }), "forged.posa"));
}

TEST(Checkpoint, WrongMagicIsRejected) {
  Bytes file = sample_checkpoint().encode();
  file[0] = 'X';
  const std::string what = error_of([&] { Checkpoint::decode(file, "other.bin"); });
  EXPECT_TRUE(contains(what, "other.bin")) << what;
  EXPECT_TRUE(contains(what, "not a posa checkpoint")) << what;
}

TEST(Checkpoint, WrongVersionIsRejectedNamingTheVersion) {
  Bytes file = sample_checkpoint().encode();
  file[8] = static_cast<std::uint8_t>(kCheckpointVersion + 1);  // little-endian u32 after the magic
  const std::string what = error_of([&] { Checkpoint::decode(file, "new.posa"); });
  EXPECT_TRUE(contains(what, "new.posa")) << what;
  static_assert(kCheckpointVersion == 1, "update the expected message");
  EXPECT_TRUE(contains(what, "format version 2")) << what;
  EXPECT_TRUE(contains(what, "reads version 1")) << what;
}

TEST_F(CheckpointFile, WriteReadThroughAFile) {
  const fs::path path = dir_ / "run.posa";
  const Checkpoint ck = sample_checkpoint();
  ck.write(path);
  ASSERT_TRUE(fs::exists(path));
  EXPECT_EQ(fs::file_size(path), ck.encode().size());
  EXPECT_EQ(read_file(path), ck.encode());
  EXPECT_EQ(Checkpoint::read(path).sections(), ck.sections());
  // Only the target is left behind: no temporary file.
  EXPECT_FALSE(fs::exists(path.string() + ".tmp"));
  int entries = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir_)) ++entries;
  EXPECT_EQ(entries, 1);
}

TEST_F(CheckpointFile, PartsAreWrittenInOrderAndTheHookRunsBeforeTheLast) {
  const fs::path path = dir_ / "parts.bin";
  const Bytes a(3 << 20, 1), b{2, 3};  // a is written in several calls
  Bytes last{0, 0};
  int hooks = 0;
  write_parts_atomic(path, {a, b, last}, [&] {
    ++hooks;
    last[0] = 9;  // in place: the part's span points at these bytes
    last[1] = 8;
  });
  EXPECT_EQ(hooks, 1);
  Bytes expected = a;
  expected.insert(expected.end(), {2, 3, 9, 8});
  EXPECT_EQ(read_file(path), expected);
  EXPECT_FALSE(fs::exists(path.string() + ".tmp"));
}

TEST_F(CheckpointFile, WriteReplacesAnExistingFile) {
  const fs::path path = dir_ / "run.posa";
  Checkpoint first;
  first.set("a", Bytes(1000, 1));
  first.write(path);
  Checkpoint second;
  second.set("b", {2});
  second.write(path);
  EXPECT_EQ(Checkpoint::read(path).sections(), second.sections());
  EXPECT_EQ(fs::file_size(path), second.encode().size());
  EXPECT_FALSE(fs::exists(path.string() + ".tmp"));
}

TEST_F(CheckpointFile, TruncatedFileIsRejectedNamingTheFile) {
  const fs::path path = dir_ / "cut.posa";
  const Bytes file = sample_checkpoint().encode();
  for (std::size_t n :
       {std::size_t{0}, std::size_t{7}, std::size_t{27}, file.size() / 2, file.size() - 1}) {
    {
      std::ofstream out(path, std::ios::binary | std::ios::trunc);
      out.write(reinterpret_cast<const char*>(file.data()), static_cast<std::streamsize>(n));
    }
    ASSERT_EQ(fs::file_size(path), n);
    const std::string what = error_of([&] { Checkpoint::read(path); });
    EXPECT_TRUE(contains(what, path.string())) << n << ": " << what;
  }
}

TEST_F(CheckpointFile, WriteIntoAMissingDirectoryThrows) {
  const fs::path path = dir_ / "no" / "such" / "dir" / "ck.posa";
  const std::string what = error_of([&] { sample_checkpoint().write(path); });
  EXPECT_TRUE(contains(what, "cannot write")) << what;
  EXPECT_TRUE(contains(what, (dir_ / "no").string())) << what;
}

TEST(Checkpoint, ReadingANonexistentFileNamesThePath) {
  const fs::path path = fs::temp_directory_path() / "posa-test-does-not-exist" / "ck.posa";
  ASSERT_FALSE(fs::exists(path));
  const std::string what = error_of([&] { Checkpoint::read(path); });
  EXPECT_TRUE(contains(what, path.string())) << what;
  EXPECT_TRUE(contains(what, "cannot open")) << what;
}

// --- ByteReader / ByteWriter -----------------------------------------------

TEST(Bytes, RoundTripOfEveryKind) {
  ByteWriter w;
  w.put<std::int32_t>(-7);
  w.put<double>(0.1);
  w.put<std::uint8_t>(200);
  w.put_string("hello");
  w.put_string("");
  const std::vector<float> arr = {1.5f, -2.0f};
  w.put_array(arr.data(), arr.size());
  MatrixD m(2, 3);
  m << 1, 2, 3, 4, 5, 6;
  w.put_matrix(m);
  w.put_matrix(m.transpose());  // an expression is stored as its dense value
  const Eigen::Matrix<double, 2, 3, Eigen::RowMajor> row_major = m;
  w.put_matrix(row_major);  // and row-major storage as its column-major value
  // Little-endian, no padding.
  EXPECT_EQ(w.bytes().size(),
            4 + 8 + 1 + (8 + 5) + 8 + (8 + 8) + (16 + 48) + (16 + 48) + (16 + 48));
  EXPECT_EQ(w.bytes()[0], 0xf9);

  ByteReader r(w.bytes(), "test data");
  EXPECT_EQ(r.get<std::int32_t>(), -7);
  EXPECT_EQ(r.get<double>(), 0.1);
  EXPECT_EQ(r.get<std::uint8_t>(), 200);
  EXPECT_EQ(r.get_string(), "hello");
  EXPECT_EQ(r.get_string(), "");
  EXPECT_EQ(r.get_array<float>(), arr);
  EXPECT_EQ(r.get_matrix<double>(), m);
  EXPECT_EQ(r.get_matrix<double>(3, 2, "transposed"), MatrixD(m.transpose()));
  EXPECT_EQ(r.get_matrix<double>(2, 3, "row-major"), m);
  EXPECT_EQ(r.remaining(), 0u);
  EXPECT_NO_THROW(r.expect_end());
}

TEST(Bytes, ReadingPastTheEndThrows) {
  ByteWriter w;
  w.put<std::uint32_t>(1);
  ByteReader r(w.bytes(), "section 'x'");
  EXPECT_EQ(r.get<std::uint16_t>(), 1);
  const std::string what = error_of([&] { r.get<std::uint32_t>(); });
  EXPECT_TRUE(contains(what, "section 'x' is truncated")) << what;
  EXPECT_EQ(r.remaining(), 2u);  // a failed read consumes nothing
  EXPECT_EQ(r.get<std::uint16_t>(), 0);
  EXPECT_THROW(r.get<std::uint8_t>(), Error);

  ByteReader empty(nullptr, 0, "nothing");
  EXPECT_THROW(empty.get<double>(), Error);
  EXPECT_NO_THROW(empty.expect_end());
}

TEST(Bytes, HugeLengthPrefixThrowsInsteadOfAllocating) {
  for (std::uint64_t n :
       {std::uint64_t{17}, std::uint64_t{1} << 40, std::numeric_limits<std::uint64_t>::max()}) {
    ByteWriter w;
    w.put<std::uint64_t>(n);
    w.put<std::uint64_t>(0);  // 8 bytes of data, fewer than claimed
    w.put<std::uint64_t>(0);
    ByteReader s(w.bytes(), "blob");
    EXPECT_TRUE(contains(error_of([&] { s.get_string(); }), "length exceeds the data")) << n;
    ByteReader a(w.bytes(), "blob");
    EXPECT_THROW(a.get_array<double>(), Error) << n;
    ByteReader b(w.bytes(), "blob");
    EXPECT_THROW(b.get_array<std::uint8_t>(), Error) << n;
  }
  // An array of 2 doubles needs 16 bytes; 15 are not enough.
  ByteWriter w;
  w.put<std::uint64_t>(2);
  for (int i = 0; i < 15; ++i) w.put<std::uint8_t>(0);
  ByteReader r(w.bytes(), "blob");
  EXPECT_THROW(r.get_array<double>(), Error);
}

TEST(Bytes, HugeMatrixShapeThrowsInsteadOfAllocating) {
  // Shapes whose element count is far beyond the data, including products
  // that wrap around 2^64 (2^32 x 2^32 = 2^64 = 0 mod 2^64).
  const std::vector<std::pair<std::int64_t, std::int64_t>> shapes = {
      {1000, 1000},
      {std::int64_t{1} << 32, std::int64_t{1} << 32},
      {std::int64_t{1} << 33, std::int64_t{1} << 31},
      {std::numeric_limits<std::int64_t>::max(), 2},
      {3, std::numeric_limits<std::int64_t>::max()}};
  for (const auto& [rows, cols] : shapes) {
    ByteWriter w;
    w.put<std::int64_t>(rows);
    w.put<std::int64_t>(cols);
    w.put<double>(1.0);
    ByteReader r(w.bytes(), "matrix data");
    const std::string what = error_of([&] { r.get_matrix<double>(); });
    EXPECT_TRUE(contains(what, "matrix data")) << rows << "x" << cols << ": " << what;
  }
  ByteWriter w;
  w.put<std::int64_t>(-1);
  w.put<std::int64_t>(2);
  ByteReader r(w.bytes(), "matrix data");
  EXPECT_TRUE(contains(error_of([&] { r.get_matrix<float>(); }), "negative matrix size"));
}

TEST(Bytes, EmptyMatricesRoundTrip) {
  ByteWriter w;
  w.put_matrix(MatrixD(0, 5));
  w.put_matrix(MatrixD(4, 0));
  ByteReader r(w.bytes(), "data");
  const MatrixD a = r.get_matrix<double>();
  const MatrixD b = r.get_matrix<double>(4, 0, "b");
  EXPECT_EQ(a.rows(), 0);
  EXPECT_EQ(a.cols(), 5);
  EXPECT_EQ(b.rows(), 4);
  r.expect_end();
}

TEST(Bytes, ExpectEndWithTrailingBytesThrows) {
  ByteWriter w;
  w.put<std::uint32_t>(5);
  w.put<std::uint8_t>(1);
  w.put<std::uint8_t>(2);
  ByteReader r(w.bytes(), "section 'policy'");
  r.get<std::uint32_t>();
  const std::string what = error_of([&] { r.expect_end(); });
  EXPECT_TRUE(contains(what, "section 'policy' has 2 unexpected trailing bytes")) << what;
}

TEST(Bytes, GetMatrixChecksTheShape) {
  ByteWriter w;
  w.put_matrix(MatrixD::Zero(2, 3));
  ByteReader r(w.bytes(), "section 'critic'");
  const std::string what = error_of([&] { r.get_matrix<double>(3, 2, "value head"); });
  EXPECT_TRUE(contains(what, "section 'critic': 'value head' has shape 2x3, expected 3x2")) << what;

  ByteReader ok(w.bytes(), "section 'critic'");
  EXPECT_EQ(ok.get_matrix<double>(2, 3, "value head"), MatrixD::Zero(2, 3));
}

TEST(Bytes, TakeMovesTheBytesOut) {
  ByteWriter w;
  w.put<std::uint16_t>(0x0102);
  const Bytes b = w.take();
  EXPECT_EQ(b, (Bytes{0x02, 0x01}));
  EXPECT_TRUE(w.bytes().empty());
}

}  // namespace
}  // namespace posa::io
