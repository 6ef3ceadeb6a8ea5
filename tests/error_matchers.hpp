#pragma once
// Checks that code fails with a posa::Error whose one-line message names
// the problem.

#include <gtest/gtest.h>

#include <functional>
#include <string>
#include <vector>

#include "posa/core/error.hpp"

namespace posa::testing {

// The message of the posa::Error that `fn` throws; a test failure if it
// throws nothing or something else.
inline std::string error_message(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const posa::Error& e) {
    return e.what();
  } catch (...) {
    ADD_FAILURE() << "threw something other than posa::Error";
    return "";
  }
  ADD_FAILURE() << "did not throw";
  return "";
}

// `fn` throws a posa::Error whose message contains every fragment.
inline void expect_error(const std::function<void()>& fn,
                         const std::vector<std::string>& fragments) {
  const std::string msg = error_message(fn);
  for (const auto& f : fragments)
    EXPECT_NE(msg.find(f), std::string::npos) << "message '" << msg << "' lacks '" << f << "'";
}

}  // namespace posa::testing
