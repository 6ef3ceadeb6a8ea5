#pragma once
// posa reports bad input with exceptions carrying one line that names the
// problem and, where it helps, what is allowed. The CLI prints that line.

#include <stdexcept>
#include <string>

namespace posa {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

}  // namespace posa

// Throws posa::Error with `message` unless `condition` holds. A macro so
// that the message is only built when the check fails: checks sit in hot
// paths (every step, every forward pass) that must not allocate.
#define POSA_REQUIRE(condition, message)            \
  do {                                              \
    if (!(condition)) throw ::posa::Error(message); \
  } while (false)

namespace posa {}  // namespace posa
