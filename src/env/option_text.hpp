#pragma once
// Text of task options (internal to src/env): numbers read exactly and
// written so that they read back the same.

#include <charconv>
#include <string>
#include <system_error>

namespace posa::env::detail {

// Shortest text that reads back as the same double.
inline std::string format_double(double value) {
  char buf[64];
  const auto result = std::to_chars(buf, buf + sizeof(buf), value);
  return {buf, result.ptr};
}

// The whole of `text` as a number of type T; false when it is not one.
template <class T>
bool parse_number(const std::string& text, T& out) {
  if (text.empty()) return false;
  const char* end = text.data() + text.size();
  const auto result = std::from_chars(text.data(), end, out);
  return result.ec == std::errc() && result.ptr == end;
}

}  // namespace posa::env::detail
