#pragma once
// Numbers in messages and logs: six significant digits ("%.6g"), the form
// posa's errors and log lines print.

#include <cstdio>
#include <string>

namespace posa {

inline std::string number_text(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", x);
  return buf;
}

}  // namespace posa
