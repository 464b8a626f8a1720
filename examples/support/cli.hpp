#pragma once
/// @file
/// Command-line numbers of the examples: an option's value parsed as a double or an int, with a
/// coneflow::Error naming the option, the value and what is allowed. A helper of the examples and
/// benchmarks, not part of the library.

#include <cmath>
#include <exception>
#include <limits>
#include <sstream>
#include <string>

#include "coneflow/core/error.hpp"

namespace coneflow::examples {

/// What an option allows, for the messages below: "WHAT in [lo, hi]", "WHAT >= lo", ... (the
/// bounds with 12 significant digits: 1e-09, not 1.0000000000000001e-09).
inline std::string cli_allowed_range(const char* what, double lo, double hi) {
  const bool has_lo = lo > -std::numeric_limits<double>::max();
  const bool has_hi = hi < std::numeric_limits<double>::max();
  std::ostringstream out;
  out.precision(12);
  out << what;
  if (has_lo && has_hi) out << " in [" << lo << ", " << hi << "]";
  else if (has_lo) out << " >= " << lo;
  else if (has_hi) out << " <= " << hi;
  return out.str();
}

/// Whether the whole of `text` is one finite number (std::stod syntax), stored in `v`.
inline bool cli_number(const char* text, double& v) {
  std::size_t used = 0;
  try {
    v = std::stod(text, &used);
  } catch (const std::exception&) {
    return false;  // no number at all, or out of double's range
  }
  return used > 0 && text[used] == '\0' && std::isfinite(v);
}

/// `text` (the value of command-line option `option`) as a finite number in [lo, hi]; the whole
/// text must be the number (std::stod syntax, so "1e3" is accepted). Throws coneflow::Error
/// "OPTION = 'TEXT' is invalid: a finite number in [lo, hi]" otherwise.
inline double parse_double(const std::string& option, const char* text,
                           double lo = -std::numeric_limits<double>::max(),
                           double hi = std::numeric_limits<double>::max()) {
  double v = 0;
  if (!cli_number(text, v) || v < lo || v > hi)
    detail::throw_invalid(option, detail::concat("'", text, "'"),
                          cli_allowed_range("a finite number", lo, hi));
  return v;
}

/// `text` (the value of command-line option `option`) as an integer in [lo, hi]. Parsed as a
/// number first, so "1e3" is 1000; a fractional value is an error, as is one out of range.
/// Throws coneflow::Error "OPTION = 'TEXT' is invalid: an integer in [lo, hi]" otherwise.
inline int parse_int(const std::string& option, const char* text,
                     int lo = std::numeric_limits<int>::min(),
                     int hi = std::numeric_limits<int>::max()) {
  const std::string allowed = cli_allowed_range(
      "an integer", lo > std::numeric_limits<int>::min() ? lo : -std::numeric_limits<double>::max(),
      hi < std::numeric_limits<int>::max() ? hi : std::numeric_limits<double>::max());
  double v = 0;
  if (!cli_number(text, v) || v != std::floor(v) || v < lo || v > hi)
    detail::throw_invalid(option, detail::concat("'", text, "'"), allowed);
  return static_cast<int>(v);
}

}  // namespace coneflow::examples
