#pragma once
// Little-endian binary encoding of the values posa stores in checkpoints.
// The reader checks every length against what is left, so a truncated or
// corrupted payload is an Error, never an out-of-bounds read.

#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "posa/core/error.hpp"
#include "posa/core/rng.hpp"
#include "posa/core/types.hpp"

namespace posa::io {

class ByteWriter {
 public:
  ByteWriter() = default;
  // Writes into `reuse`'s memory, its bytes cleared.
  explicit ByteWriter(std::vector<std::uint8_t> reuse) : bytes_(std::move(reuse)) {
    bytes_.clear();
  }
  template <class T>
  requires std::is_arithmetic_v<T>
  void put(T value) { append(&value, sizeof(T)); }
  void put_string(std::string_view s) {
    put<std::uint64_t>(s.size());
    append(s.data(), s.size());
  }
  template <class T>
  void put_array(const T* data, std::size_t count) {
    put<std::uint64_t>(count);
    append(data, count * sizeof(T));
  }
  template <class Derived>
  void put_matrix(const Eigen::DenseBase<Derived>& m) {
    using T = typename Derived::Scalar;
    put<std::int64_t>(m.rows());
    put<std::int64_t>(m.cols());
    // Column-major storage is the record's layout: taken as it is, without
    // the copy an expression needs (the critic's replay is 64 MB at
    // m = 1000).
    if constexpr (std::is_base_of_v<Eigen::PlainObjectBase<Derived>, Derived> &&
                  (!Derived::IsRowMajor || Derived::IsVectorAtCompileTime)) {
      append(m.derived().data(), static_cast<std::size_t>(m.size()) * sizeof(T));
    } else {
      const MatrixT<T> dense = m;
      append(dense.data(), static_cast<std::size_t>(dense.size()) * sizeof(T));
    }
  }

  [[nodiscard]] const std::vector<std::uint8_t>& bytes() const { return bytes_; }
  std::vector<std::uint8_t> take() { return std::move(bytes_); }

 private:
  void append(const void* data, std::size_t n) {
    const auto* p = static_cast<const std::uint8_t*>(data);
    bytes_.insert(bytes_.end(), p, p + n);
  }
  std::vector<std::uint8_t> bytes_;
};

class ByteReader {
 public:
  // `what` names the data in error messages (e.g. "checkpoint section 'policy'").
  ByteReader(const std::uint8_t* data, std::size_t size, std::string what)
      : data_(data), size_(size), what_(std::move(what)) {}
  explicit ByteReader(const std::vector<std::uint8_t>& bytes, std::string what = "data")
      : ByteReader(bytes.data(), bytes.size(), std::move(what)) {}
  // The reader does not own its bytes: refuse temporaries.
  ByteReader(std::vector<std::uint8_t>&&, std::string) = delete;
  explicit ByteReader(std::vector<std::uint8_t>&&) = delete;

  template <class T>
  requires std::is_arithmetic_v<T> T get() {
    T value;
    copy_out(&value, sizeof(T));
    return value;
  }
  std::string get_string() {
    const auto n = checked_count(get<std::uint64_t>(), 1);
    std::string s(n, '\0');
    copy_out(s.data(), n);
    return s;
  }
  template <class T>
  std::vector<T> get_array() {
    const auto n = checked_count(get<std::uint64_t>(), sizeof(T));
    std::vector<T> v(n);
    copy_out(v.data(), n * sizeof(T));
    return v;
  }
  template <class T>
  MatrixT<T> get_matrix() {
    const auto rows = get<std::int64_t>();
    const auto cols = get<std::int64_t>();
    POSA_REQUIRE(rows >= 0 && cols >= 0, what_ + " is corrupted: negative matrix size");
    // Bound rows before multiplying: rows * cols can wrap around 2^64 (a
    // 2^32 x 2^32 header would pass as 0 elements and then fail to allocate).
    const auto r = static_cast<std::uint64_t>(rows);
    const auto c = static_cast<std::uint64_t>(cols);
    POSA_REQUIRE(c == 0 || r <= remaining() / sizeof(T) / c,
                 what_ + " is truncated or corrupted (a length exceeds the data)");
    const auto n = checked_count(r * c, sizeof(T));
    MatrixT<T> m(rows, cols);
    copy_out(m.data(), n * sizeof(T));
    return m;
  }
  // Reads a matrix and checks its shape.
  template <class T>
  MatrixT<T> get_matrix(Index rows, Index cols, const std::string& name) {
    MatrixT<T> m = get_matrix<T>();
    POSA_REQUIRE(m.rows() == rows && m.cols() == cols,
                 what_ + ": '" + name + "' has shape " + std::to_string(m.rows()) + "x" +
                     std::to_string(m.cols()) + ", expected " + std::to_string(rows) + "x" +
                     std::to_string(cols));
    return m;
  }

  [[nodiscard]] std::size_t remaining() const { return size_ - pos_; }
  [[nodiscard]] const std::string& what() const { return what_; }
  // Errors unless everything has been read (trailing bytes mean a mismatch).
  void expect_end() const {
    POSA_REQUIRE(pos_ == size_,
                 what_ + " has " + std::to_string(size_ - pos_) + " unexpected trailing bytes");
  }

 private:
  std::size_t checked_count(std::uint64_t n, std::size_t elem) const {
    POSA_REQUIRE(n <= remaining() / elem,
                 what_ + " is truncated or corrupted (a length exceeds the data)");
    return static_cast<std::size_t>(n);
  }
  void copy_out(void* dst, std::size_t n) {
    POSA_REQUIRE(n <= remaining(), what_ + " is truncated");
    if (n > 0) std::memcpy(dst, data_ + pos_, n);
    pos_ += n;
  }
  const std::uint8_t* data_;
  std::size_t size_;
  std::size_t pos_ = 0;
  std::string what_;
};

inline void put_rng(ByteWriter& out, const Rng& rng) {
  const Rng::State s = rng.state();
  for (auto w : s.s) out.put(w);
  out.put(s.seed);
  out.put(s.spare_normal);
  out.put<std::uint8_t>(s.has_spare ? 1 : 0);
}

inline void get_rng(ByteReader& in, Rng& rng) {
  Rng::State s{};
  for (auto& w : s.s) w = in.get<std::uint64_t>();
  s.seed = in.get<std::uint64_t>();
  s.spare_normal = in.get<double>();
  s.has_spare = in.get<std::uint8_t>() != 0;
  rng.set_state(s);
}

}  // namespace posa::io
