// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The few pieces of JSON that coneflow's summaries need: numbers that stay valid JSON whatever
/// their value, and escaped strings.

#include <cmath>
#include <cstdio>
#include <string>

namespace coneflow {

/// `v` as a JSON number with 17 significant digits (enough to read back the same double), or
/// `null` when it is not finite: JSON has no NaN or infinity, and a summary with a bare `nan` is
/// not JSON at all.
inline std::string json_number(double v) {
  if (!std::isfinite(v)) return "null";
  char text[40];
  std::snprintf(text, sizeof text, "%.17g", v);
  return text;
}

/// `s` as a JSON string literal, quotes included: backslash, quote and control characters
/// escaped.
inline std::string json_string(const std::string& s) {
  std::string out = "\"";
  for (const char ch : s) {
    const auto c = static_cast<unsigned char>(ch);
    switch (ch) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\t': out += "\\t"; break;
      case '\r': out += "\\r"; break;
      default:
        if (c < 0x20) {
          char esc[8];
          std::snprintf(esc, sizeof esc, "\\u%04x", c);
          out += esc;
        } else {
          out += ch;
        }
    }
  }
  return out + "\"";
}

}  // namespace coneflow
