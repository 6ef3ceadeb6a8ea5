#pragma once
// The names of an enumeration's values, written once as a table: the
// module's parse and name functions, the run specification's settings and
// the help texts all read it. Each enumeration E offers its table as
// all_names(E) (found by argument-dependent lookup).

#include <span>
#include <string>
#include <string_view>

#include "posa/core/error.hpp"

namespace posa {

template <class E>
struct NamedValue {
  E value;
  const char* name;
};

// "unknown" for a value outside the table (a cast from a bad integer).
template <class E>
const char* name_of(std::span<const NamedValue<E>> table, E value) {
  for (const auto& v : table)
    if (v.value == value) return v.name;
  return "unknown";
}

// "a, b, c" (or with another separator).
template <class E>
std::string choices_of(std::span<const NamedValue<E>> table, std::string_view separator = ", ") {
  std::string out;
  for (const auto& v : table) {
    if (!out.empty()) out += separator;
    out += v.name;
  }
  return out;
}

// The value named `text`; an Error "unknown <what> 'text' (allowed: ...)".
template <class E>
E parse_named(std::span<const NamedValue<E>> table, std::string_view text, std::string_view what) {
  for (const auto& v : table)
    if (text == v.name) return v.value;
  throw Error("unknown " + std::string(what) + " '" + std::string(text) +
              "' (allowed: " + choices_of(table) + ")");
}

}  // namespace posa

// Defines, in the enumeration's namespace, all_names(E) over `table` (an
// array of NamedValue<E>), `E parse(const std::string&)` (an Error naming
// `what` for an unknown text) and `const char* name(E)`.
#define POSA_DEFINE_ENUM_NAMES(E, table, what, parse, name) \
  std::span<const ::posa::NamedValue<E>> all_names(E) {     \
    return table;                                           \
  }                                                         \
  E parse(const std::string& text) {                        \
    return ::posa::parse_named(all_names(E{}), text, what); \
  }                                                         \
  const char* name(E value) {                               \
    return ::posa::name_of(all_names(value), value);        \
  }
