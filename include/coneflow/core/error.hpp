// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The one exception type of coneflow and the helpers that build its messages.

#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

namespace coneflow {

/// Every error coneflow reports: bad input (a field, its value and what is allowed), malformed
/// files (with the line number), or a numerical failure that cannot be reported as a status.
class Error : public std::runtime_error {
 public:
  /// An error with the full message (field, value and what is allowed).
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

namespace detail {

template <class... Parts>
std::string concat(Parts&&... parts) {
  std::ostringstream out;
  out.precision(17);
  (out << ... << std::forward<Parts>(parts));
  return out.str();
}

/// Throws an Error naming the field, the offending value and what is allowed.
template <class Value>
[[noreturn]] void throw_invalid(const std::string& field, const Value& value,
                                const std::string& allowed) {
  throw Error(concat(field, " = ", value, " is invalid: ", allowed));
}

}  // namespace detail
}  // namespace coneflow
