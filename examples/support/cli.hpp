#pragma once
/// @file
/// The one command-line parser of the examples and benchmarks (not part of the library):
/// CommandLine walks argv option by option, parse_or_exit turns any mistake into the same
/// behaviour everywhere (the message naming the option, its value and what is allowed, then the
/// usage line, on stderr, and exit code 2; --help or -h prints the usage line on stdout and exits
/// 0). The numbers are parsed by parse_double / parse_int below.
///
/// Why not CLI11: the programs' options are a handful each, the messages must keep the
/// library's "FIELD = VALUE is invalid: ALLOWED" form that their CTests (examples/*.args) check,
/// and a header of ours costs no extra package on the two-command set-up.

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <initializer_list>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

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

/// A command-line mistake (an unknown option, a missing or bad value): reported with the usage
/// line and exit code 2 by parse_or_exit.
struct CommandLineError : Error {
  using Error::Error;
};

/// argv walked one argument at a time:
///
///     CommandLine args(argc, argv, usage);
///     while (args.next()) {
///       if (args.is("--steps")) o.steps = args.integer(1);
///       else if (args.is("--json")) o.json = args.value();
///       else args.unknown();
///     }
///
/// next() answers --help and -h itself (usage on stdout, exit 0). Every error is a CommandLineError
/// whose message names the option and the value.
class CommandLine {
 public:
  /// `usage`: the usage line(s), printed by --help (kept as a pointer: a string literal).
  CommandLine(int argc, char** argv, const char* usage) : argc_(argc), argv_(argv), usage_(usage) {}

  /// Steps to the next argument; false after the last. --help / -h print the usage line on
  /// stdout and exit 0 here, so that no program has to remember them.
  bool next() {
    if (++i_ >= argc_) return false;
    arg_ = argv_[i_];
    if (arg_ == "--help" || arg_ == "-h") {
      std::puts(usage_);
      std::exit(0);
    }
    return true;
  }

  /// The current argument, as typed.
  const std::string& arg() const { return arg_; }

  /// Whether the current argument is option `name` (e.g. "--steps").
  bool is(const char* name) const { return arg_ == name; }

  /// Whether the current argument is not an option (does not start with '-'): a file name.
  bool positional() const { return arg_.empty() || arg_[0] != '-'; }

  /// The value of the current option: the next argument, consumed. CommandLineError "OPTION needs a
  /// value" when there is none.
  const char* value() {
    if (i_ + 1 >= argc_) throw CommandLineError(detail::concat(arg_, " needs a value"));
    return argv_[++i_];
  }

  /// The next value as a finite number in [lo, hi] (parse_double's rules and message). `name`
  /// replaces the option in the message for the second value of a multi-value option.
  double number(double lo = -std::numeric_limits<double>::max(),
                double hi = std::numeric_limits<double>::max(), const char* name = nullptr) {
    const std::string option = name ? name : arg_;
    const char* text = value();
    return rethrow_as_usage([&] { return parse_double(option, text, lo, hi); });
  }

  /// The next value as an integer in [lo, hi] (parse_int's rules and message).
  int integer(int lo = std::numeric_limits<int>::min(), int hi = std::numeric_limits<int>::max(),
              const char* name = nullptr) {
    const std::string option = name ? name : arg_;
    const char* text = value();
    return rethrow_as_usage([&] { return parse_int(option, text, lo, hi); });
  }

  /// The next value as a comma-separated list of integers in [lo, hi] ("1000,5000"; empty items
  /// skipped, at least one required), each checked as by integer().
  std::vector<int> integer_list(int lo = std::numeric_limits<int>::min(),
                                int hi = std::numeric_limits<int>::max()) {
    const std::string option = arg_;
    std::vector<int> out;
    for (const std::string& item : split(value()))
      out.push_back(rethrow_as_usage([&] { return parse_int(option, item.c_str(), lo, hi); }));
    return out;
  }

  /// The next value as a comma-separated list of names ("a,b"; at least one).
  std::vector<std::string> name_list() {
    return split(value());
  }

  /// The next value, which must be one of `allowed`; its index in `allowed`. CommandLineError
  /// "OPTION = VALUE is invalid: a, b or c" otherwise.
  std::size_t choice(std::initializer_list<const char*> allowed) {
    const std::string v = value();
    std::size_t k = 0;
    for (const char* a : allowed) {
      if (v == a) return k;
      ++k;
    }
    throw CommandLineError(detail::concat(arg_, " = ", v, " is invalid: ", one_of(allowed)));
  }

  /// Rejects the current argument: CommandLineError "argument = ARG is invalid: one of the options in
  /// the usage line".
  [[noreturn]] void unknown() const {
    throw CommandLineError(
        detail::concat("argument = ", arg_, " is invalid: one of the options in the usage line"));
  }

  /// "a, b or c" (the allowed values of a choice, for messages).
  static std::string one_of(std::initializer_list<const char*> allowed) {
    std::string out;
    std::size_t k = 0;
    for (const char* a : allowed) {
      if (k > 0) out += k + 1 == allowed.size() ? " or " : ", ";
      out += a;
      ++k;
    }
    return out;
  }

 private:
  /// `text`'s comma-separated items (empty ones skipped); CommandLineError if there is none.
  std::vector<std::string> split(const char* text) const {
    std::vector<std::string> out;
    std::string item;
    for (const char* c = text;; ++c) {
      if (*c == ',' || *c == '\0') {
        if (!item.empty()) out.push_back(item);
        item.clear();
        if (*c == '\0') break;
      } else {
        item += *c;
      }
    }
    if (out.empty())
      throw CommandLineError(detail::concat(arg_, " = '", text, "' is invalid: a comma-separated list"));
    return out;
  }

  template <class F>
  static auto rethrow_as_usage(F f) -> decltype(f()) {
    try {
      return f();
    } catch (const Error& e) {
      throw CommandLineError(e.what());
    }
  }

  int argc_;
  char** argv_;
  const char* usage_;
  int i_ = 0;
  std::string arg_;
};

/// `parse()` (a program's option parsing, returning its options) with the one behaviour on a
/// mistake: any exception it throws (a CommandLineError, or a coneflow::Error from a check of the
/// options together) is printed as "error: MESSAGE" and the usage line on stderr, and the
/// program exits with code 2, the code of bad usage in every example and benchmark.
template <class Parse>
auto parse_or_exit(const char* usage, Parse parse) -> decltype(parse()) {
  try {
    return parse();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n%s\n", e.what(), usage);
    std::exit(2);
  }
}

}  // namespace coneflow::examples
