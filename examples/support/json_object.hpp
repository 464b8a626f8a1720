#pragma once
/// @file
/// The one JSON writer of the examples and benchmarks (not part of the library): a flat or nested
/// object built member by member, numbers and strings through io/json_writer.hpp (17 significant
/// digits, null for what JSON cannot hold, escaped strings), so that no program writes JSON text
/// by hand.

#include <string>
#include <type_traits>
#include <vector>

#include "coneflow/io/json_writer.hpp"

namespace coneflow::examples {

/// A JSON object written member by member, in insertion order, one member a line:
///
///     JsonObject j;
///     j.add("case", "moment").add("elements", 96).add("error", 1.5e-3);
///     write_file_atomically(path, [&](std::ostream& s) { s << j.str(); });
class JsonObject {
 public:
  /// A string member (escaped by json_string).
  JsonObject& add(const std::string& key, const std::string& v) { return raw(key, json_string(v)); }
  /// A string member from a literal (not converted to bool).
  JsonObject& add(const std::string& key, const char* v) { return add(key, std::string(v)); }
  /// A boolean member.
  JsonObject& add(const std::string& key, bool v) { return raw(key, v ? "true" : "false"); }
  /// A number member: integers exactly, floating point by json_number (null if not finite).
  template <class T, class = std::enable_if_t<std::is_arithmetic<T>::value>>
  JsonObject& add(const std::string& key, T v) {
    if constexpr (std::is_integral<T>::value) return raw(key, std::to_string(v));
    else return raw(key, json_number(static_cast<double>(v)));
  }
  /// An array of numbers (json_number each).
  JsonObject& add(const std::string& key, const std::vector<double>& v) {
    std::string text = "[";
    for (std::size_t k = 0; k < v.size(); ++k) text += (k ? ", " : "") + json_number(v[k]);
    return raw(key, text + "]");
  }
  /// A nested object.
  JsonObject& add(const std::string& key, const JsonObject& v) { return raw(key, v.str(1)); }
  /// An array of objects, one a line, each on one line ("[{...}, {...}]" spread over lines).
  JsonObject& add(const std::string& key, const std::vector<JsonObject>& v) {
    std::string text = "[";
    for (std::size_t k = 0; k < v.size(); ++k) text += (k ? ",\n    " : "\n    ") + v[k].line();
    return raw(key, text + (v.empty() ? "]" : "\n  ]"));
  }
  /// The members of `other`, appended in their order (a case's own members in a summary).
  JsonObject& append(const JsonObject& other) {
    members_.insert(members_.end(), other.members_.begin(), other.members_.end());
    return *this;
  }
  /// A member whose value is already JSON text (an array of objects, a record's to_json()).
  JsonObject& raw(const std::string& key, const std::string& json) {
    members_.push_back(json_string(key) + ": " + json);
    return *this;
  }

  /// The object on one line: {"a": 1, "b": 2}.
  std::string line() const {
    std::string out = "{";
    for (std::size_t k = 0; k < members_.size(); ++k) out += (k ? ", " : "") + members_[k];
    return out + "}";
  }

  /// The object's text; `depth` levels of two-space indentation for a nested object. The
  /// outermost object ends with a newline.
  std::string str(int depth = 0) const {
    const std::string pad(2 * (depth + 1), ' ');
    std::string out = "{";
    for (std::size_t k = 0; k < members_.size(); ++k)
      out += (k ? ",\n" : "\n") + pad + members_[k];
    out += members_.empty() ? "}" : "\n" + std::string(2 * depth, ' ') + "}";
    return depth == 0 ? out + "\n" : out;
  }

 private:
  std::vector<std::string> members_;  // "KEY": VALUE, in order
};

}  // namespace coneflow::examples
