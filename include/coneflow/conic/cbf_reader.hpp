// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Reader of the Conic Benchmark Format (CBF, version 3, as used by CBLIB and MOSEK) into a
/// ConicProblem.
///
/// Mapping. CBF states `min/max g_obj  s.t.  g_i in K_i, G_i >= 0 (PSD), x_j in K_j, X_j >= 0`
/// with `g_i = sum_j <F_ij, X_j> + sum_j a_ij x_j + b_i` and `G_i = sum_j x_j H_ij + D_i`. Our
/// variables are the scalar x (in CBF order), followed by one svec block per PSD variable X_j
/// (svec order and sqrt(2) scaling of conic/cone.hpp, so `<F, X>` = svec(F)' svec(X)). Our rows
/// `A x + s = b, s in K` come in this fixed order:
///   1. the CON rows in file order, one cone per CON cone line (a free `F` chunk constrains
///      nothing and takes no row; `CbfModel::constraint_rows` maps CBF rows to ours). L+ / L= /
///      Q / QR give rows `-(a x + F part) + s = b`; L- gives `(a x + F part) + s = -b`.
///   2. the VAR domains in file order, one cone per non-free chunk: `-x + s = 0` (`x + s = 0`
///      for L-).
///   3. the PSDCON blocks in file order, svec rows: `-sum_j x_j svec(H_ij) + s = svec(D_i)`.
///   4. the PSD variables in file order: `-svec(X_j) + s = 0` in a PSD cone.
/// All non-PSD cones thus come before all PSD cones, and no cones are merged, so the writer's
/// output (all variables free, scalar CON rows then PSDCON blocks) reads back into exactly the
/// problem that was read: read(write(read(file))) == read(file), to the last bit.
///
/// Every malformed input throws coneflow::Error "`<source>`: line N: `<what was wrong, what was
/// expected>`"; the reader never allocates more than the sizes declared in the file allow, and
/// those are capped by CbfReadOptions::max_size.

#include <charconv>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <istream>
#include <limits>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include "coneflow/conic/cone.hpp"
#include "coneflow/conic/problem.hpp"
#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"

namespace coneflow {

/// Limits of the CBF reader, which guard against files whose declared sizes would exhaust memory.
struct CbfReadOptions {
  /// Largest accepted value of any declared count (variables, rows, entries, PSD svec sizes) and
  /// of the total number of our variables and rows. Must lie in [1, 1e9]. A fuzzer should set a
  /// small value (e.g. 1e6): 1e8 variables take several GB once assembled.
  long long max_size = 100000000;
};

/// A CBF problem as read: our minimisation problem plus what is needed to report results in the
/// file's own terms.
struct CbfModel {
  ConicProblem problem;  ///< minimises the file's objective, or its negative if `maximize`
  bool maximize = false; ///< the file says OBJSENSE MAX: problem.q and the constant are negated
  Index scalar_variables = 0;              ///< CBF's scalar x: our variables [0, scalar_variables)
  std::vector<Index> psd_variable_orders;  ///< order of each PSD variable X_j
  std::vector<Index> psd_variable_offsets; ///< first of our variables holding svec(X_j)
  std::vector<Index> constraint_rows;      ///< our row of each CBF CON row, -1 for free (F) rows
  std::vector<Index> psd_constraint_rows;  ///< our first row of each PSDCON block

  /// The objective in the file's sense, given the objective of `problem` (e.g. Info::primal_objective).
  double file_objective(double minimised_objective) const {
    return maximize ? -minimised_objective : minimised_objective;
  }
};

namespace detail {

/// Line-oriented tokenizer of a CBF stream: skips blank lines and `#` comments, keeps the line
/// number, and builds the error messages.
class CbfLines {
 public:
  CbfLines(std::istream& in, std::string source) : in_(in), source_(std::move(source)) {}

  /// Advances to the next line holding tokens; false at the end of the input.
  bool next() {
    while (std::getline(in_, text_)) {
      ++line_;
      const std::size_t hash = text_.find('#');
      if (hash != std::string::npos) text_.resize(hash);
      tokens_.clear();
      std::size_t i = 0;
      const std::size_t size = text_.size();
      while (i < size) {
        while (i < size && is_space(text_[i])) ++i;
        if (i == size) break;
        const std::size_t start = i;
        while (i < size && !is_space(text_[i])) ++i;
        tokens_.push_back({start, i - start});
      }
      if (!tokens_.empty()) return true;
    }
    ++line_;  // the end of the input is reported on the line after the last one
    at_end_ = true;
    tokens_.clear();
    return false;
  }

  std::size_t size() const { return tokens_.size(); }
  std::string token(std::size_t i) const { return text_.substr(tokens_[i].first, tokens_[i].second); }
  const char* begin(std::size_t i) const { return text_.data() + tokens_[i].first; }
  const char* end(std::size_t i) const { return begin(i) + tokens_[i].second; }
  long long line() const { return line_; }
  bool at_end() const { return at_end_; }
  /// The whole current line, shortened for messages.
  std::string quoted() const {
    std::string s;
    for (std::size_t i = 0; i < tokens_.size(); ++i) s += (i ? " " : "") + token(i);
    if (s.size() > 60) s = s.substr(0, 57) + "...";
    return "'" + s + "'";
  }

  template <class... Parts>
  [[noreturn]] void fail(Parts&&... parts) const {
    throw Error(concat(source_, ": line ", line_, ": ", std::forward<Parts>(parts)...));
  }

 private:
  static bool is_space(char c) {
    return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f';
  }

  std::istream& in_;
  std::string source_;
  std::string text_;
  std::vector<std::pair<std::size_t, std::size_t>> tokens_;
  long long line_ = 0;
  bool at_end_ = false;
};

/// The CBF section keywords coneflow understands.
enum class CbfSection {
  Ver, ObjSense, PsdVar, Var, Int, PsdCon, Con,
  ObjFCoord, ObjACoord, ObjBCoord, FCoord, ACoord, BCoord, HCoord, DCoord, Count
};

inline const char* cbf_section_name(CbfSection s) {
  static const char* const names[] = {"VER",       "OBJSENSE",  "PSDVAR",    "VAR",    "INT",
                                      "PSDCON",    "CON",       "OBJFCOORD", "OBJACOORD",
                                      "OBJBCOORD", "FCOORD",    "ACOORD",    "BCOORD", "HCOORD",
                                      "DCOORD"};
  return names[static_cast<int>(s)];
}

inline bool cbf_is_structure(CbfSection s) { return s <= CbfSection::Con; }

inline const char* cbf_known_keywords() {
  return "VER, OBJSENSE, PSDVAR, VAR, INT, PSDCON, CON, OBJFCOORD, OBJACOORD, OBJBCOORD, FCOORD, "
         "ACOORD, BCOORD, HCOORD, DCOORD";
}

/// One cone line of a VAR or CON section.
struct CbfChunk {
  ConeKind kind = ConeKind::Zero;
  bool free = false;      ///< F: no constraint
  bool negative = false;  ///< L-: the expression is <= 0
  Index dim = 0;
};

/// Parses a CBF stream; see the file comment for the mapping.
class CbfParser {
 public:
  CbfParser(std::istream& in, const std::string& source, const CbfReadOptions& options)
      : lines_(in, source), max_size_(options.max_size) {
    if (!(options.max_size >= 1 && options.max_size <= 1000000000))
      throw_invalid("CbfReadOptions.max_size", options.max_size, "in [1, 1e9]");
    for (auto& l : seen_) l = 0;
  }

  CbfModel parse() {
    bool first = true;
    while (lines_.next()) {
      const std::string word = lines_.token(0);
      const int section = keyword(word);
      if (section < 0) {
        if (is_unsupported_keyword(word))
          lines_.fail("section ", word, " is not supported by coneflow (supported: ",
                      cbf_known_keywords(), ")");
        lines_.fail("expected a section keyword (", cbf_known_keywords(), "), got ",
                    lines_.quoted());
      }
      const auto s = static_cast<CbfSection>(section);
      if (lines_.size() != 1)
        lines_.fail("the keyword ", word, " must stand alone on its line, got ", lines_.quoted());
      if (first && s != CbfSection::Ver)
        lines_.fail("a CBF file must start with VER, got ", word);
      first = false;
      if (seen_[section] != 0)
        lines_.fail("duplicate section ", word, " (first given at line ", seen_[section], ")");
      seen_[section] = lines_.line();
      if (cbf_is_structure(s)) {
        if (data_started_ != 0)
          lines_.fail("section ", word, " declares structure and must come before the data "
                      "sections (the first data section starts at line ", data_started_, ")");
      } else if (data_started_ == 0) {
        data_started_ = lines_.line();
        finish_structure();
      }
      section_ = s;
      switch (s) {
        case CbfSection::Ver: read_version(); break;
        case CbfSection::ObjSense: read_objsense(); break;
        case CbfSection::PsdVar: read_psd_orders(psd_var_orders_, "PSDVAR"); break;
        case CbfSection::Var: read_chunks(var_chunks_, scalar_vars_, "VAR"); break;
        case CbfSection::Int: read_int(); break;
        case CbfSection::PsdCon: read_psd_orders(psd_con_orders_, "PSDCON"); break;
        case CbfSection::Con: read_chunks(con_chunks_, cbf_rows_, "CON"); break;
        case CbfSection::ObjFCoord: read_objfcoord(); break;
        case CbfSection::ObjACoord: read_objacoord(); break;
        case CbfSection::ObjBCoord: read_objbcoord(); break;
        case CbfSection::FCoord: read_fcoord(); break;
        case CbfSection::ACoord: read_acoord(); break;
        case CbfSection::BCoord: read_bcoord(); break;
        case CbfSection::HCoord: read_hcoord(); break;
        case CbfSection::DCoord: read_dcoord(); break;
        case CbfSection::Count: break;
      }
    }
    if (first) lines_.fail("unexpected end of file: a CBF file must start with VER");
    if (data_started_ == 0) finish_structure();
    return assemble();
  }

 private:
  // ---- tokens ------------------------------------------------------------------------------

  static int keyword(const std::string& word) {
    for (int i = 0; i < static_cast<int>(CbfSection::Count); ++i)
      if (word == cbf_section_name(static_cast<CbfSection>(i))) return i;
    return -1;
  }

  static bool is_unsupported_keyword(const std::string& word) {
    return word == "POWCONES" || word == "POW*CONES" || word == "CHANGE" || word == "OBJ" ||
           word == "POWCONE" || word == "POW*CONE";
  }

  /// Next line of the current section, which must hold `fields` tokens described by `what`.
  void expect_line(std::size_t fields, const char* what) {
    if (!lines_.next())
      lines_.fail("unexpected end of file in section ", cbf_section_name(section_), ": expected ",
                  what);
    if (lines_.size() != fields) {
      const std::string first = lines_.token(0);
      if (keyword(first) >= 0 || is_unsupported_keyword(first))
        lines_.fail("section ", cbf_section_name(section_), " ended early at keyword ", first,
                    ": expected ", what);
      lines_.fail(cbf_section_name(section_), ": expected ", what, " (", fields,
                  fields == 1 ? " field" : " fields", "), got ", lines_.quoted());
    }
  }

  long long integer(std::size_t i, const char* field) const {
    const char* b = lines_.begin(i);
    const char* e = lines_.end(i);
    if (b != e && *b == '+' && e - b > 1 && b[1] != '-') ++b;
    long long value = 0;
    const auto r = std::from_chars(b, e, value);
    if (r.ec != std::errc() || r.ptr != e)
      lines_.fail(cbf_section_name(section_), ": ", field, " '", lines_.token(i),
                  "' is not an integer");
    return value;
  }

  /// A count in [0, max_size].
  long long count(std::size_t i, const char* field) const {
    const long long v = integer(i, field);
    if (v < 0)
      lines_.fail(cbf_section_name(section_), ": ", field, " = ", v, " must be >= 0");
    if (v > max_size_)
      lines_.fail(cbf_section_name(section_), ": ", field, " = ", v, " exceeds the limit ",
                  max_size_, " (CbfReadOptions::max_size)");
    return v;
  }

  /// An index in [0, bound).
  Index index(std::size_t i, const char* field, long long bound, const char* bound_name) const {
    const long long v = integer(i, field);
    if (v < 0 || v >= bound)
      lines_.fail(cbf_section_name(section_), ": ", field, " = ", v, " is out of range: ",
                  bound == 0 ? std::string("there are no ") + bound_name
                             : concat("it must lie in [0, ", bound - 1, "] (", bound, " ",
                                      bound_name, ")"));
    return static_cast<Index>(v);
  }

  template <class Real>
  Real real(std::size_t i, const char* field) const {
    const char* b = lines_.begin(i);
    const char* e = lines_.end(i);
    if (b != e && *b == '+' && e - b > 1 && b[1] != '-') ++b;
    Real value = 0;
    const auto r = std::from_chars(b, e, value, std::chars_format::general);
    if (r.ec == std::errc::result_out_of_range)
      lines_.fail(cbf_section_name(section_), ": ", field, " '", lines_.token(i),
                  "' is out of the range of double");
    if (r.ec != std::errc() || r.ptr != e)
      lines_.fail(cbf_section_name(section_), ": ", field, " '", lines_.token(i),
                  "' is not a number");
    if (!std::isfinite(value))
      lines_.fail(cbf_section_name(section_), ": ", field, " '", lines_.token(i),
                  "' must be finite");
    return value;
  }

  /// The coefficient of svec entry (k, l) for a symmetric-matrix coordinate v: v on the diagonal,
  /// sqrt(2) v off it (both triangles count in <F, X>). Read and scaled in long double so that
  /// the writer's v = a / sqrt(2) comes back as a to the last bit.
  double svec_coefficient(std::size_t token, Index k, Index l, const char* field) const {
    if (k == l) return real<double>(token, field);
    const long double v = real<long double>(token, field);
    const double scaled = static_cast<double>(v * std::sqrt(2.0L));
    if (!std::isfinite(scaled))
      lines_.fail(cbf_section_name(section_), ": ", field, " '", lines_.token(token),
                  "' times sqrt(2) overflows");
    return scaled;
  }

  /// Matrix coordinate (k, l) of an order-n symmetric matrix, lower triangle (k >= l).
  void matrix_coordinate(std::size_t tk, std::size_t tl, Index n, Index& k, Index& l) const {
    k = index(tk, "row", n, "rows in the matrix");
    l = index(tl, "column", n, "columns in the matrix");
    if (k < l)
      lines_.fail(cbf_section_name(section_), ": coordinate (", k, ", ", l,
                  ") lies above the diagonal: symmetric matrices are given by their lower "
                  "triangle (row >= column)");
  }

  /// Declared entry count of a coordinate section, read from its first line.
  long long entry_count() {
    expect_line(1, "the number of entries");
    return count(0, "number of entries");
  }

  // ---- structure ---------------------------------------------------------------------------

  void read_version() {
    expect_line(1, "the format version");
    const long long v = integer(0, "version");
    if (v < 1 || v > 4)
      lines_.fail("VER: version ", v, " is not supported (versions 1 to 4 are read, with "
                  "version 3 semantics)");
  }

  void read_objsense() {
    expect_line(1, "MIN or MAX");
    const std::string s = lines_.token(0);
    if (s == "MIN") maximize_ = false;
    else if (s == "MAX") maximize_ = true;
    else lines_.fail("OBJSENSE: expected MIN or MAX, got '", s, "'");
  }

  void read_psd_orders(std::vector<Index>& orders, const char* name) {
    expect_line(1, concat("the number of ", name, " matrices").c_str());
    const long long n = count(0, "number of matrices");
    for (long long i = 0; i < n; ++i) {
      expect_line(1, "the order of a PSD matrix");
      const long long order = integer(0, "matrix order");
      if (order < 1) lines_.fail(name, ": matrix order ", order, " must be >= 1");
      if (order > max_size_ || order * (order + 1) / 2 > max_size_)
        lines_.fail(name, ": matrix order ", order, " takes ", order, "(", order,
                    "+1)/2 svec entries, more than the limit ", max_size_,
                    " (CbfReadOptions::max_size)");
      orders.push_back(static_cast<Index>(order));
    }
  }

  void read_chunks(std::vector<CbfChunk>& chunks, long long& total, const char* name) {
    expect_line(2, name == std::string("VAR") ? "the number of variables and of cone lines"
                                             : "the number of constraint rows and of cone lines");
    total = count(0, "number of scalars");
    const long long k = count(1, "number of cone lines");
    if (k > total)
      lines_.fail(name, ": ", k, " cone lines cannot split ", total,
                  " scalars (every cone takes at least one)");
    long long sum = 0;
    for (long long i = 0; i < k; ++i) {
      expect_line(2, "a cone name and its dimension");
      CbfChunk chunk;
      const std::string cone = lines_.token(0);
      if (cone == "F") chunk.free = true;
      else if (cone == "L+") chunk.kind = ConeKind::Nonnegative;
      else if (cone == "L-") chunk.kind = ConeKind::Nonnegative, chunk.negative = true;
      else if (cone == "L=") chunk.kind = ConeKind::Zero;
      else if (cone == "Q") chunk.kind = ConeKind::SecondOrder;
      else if (cone == "QR") chunk.kind = ConeKind::RotatedSecondOrder;
      else if (cone == "EXP" || cone == "EXP*" || cone == "SVECPSD" ||
               cone.find("POW") != std::string::npos)
        lines_.fail(name, ": cone ", cone, " is not supported (supported: F, L+, L-, L=, Q, QR)");
      else
        lines_.fail(name, ": unknown cone '", cone, "' (expected F, L+, L-, L=, Q or QR)");
      const long long dim = integer(1, "cone dimension");
      const long long min_dim = chunk.kind == ConeKind::RotatedSecondOrder ? 2 : 1;
      if (dim < min_dim)
        lines_.fail(name, ": cone ", cone, " of dimension ", dim, ": it must be >= ", min_dim);
      if (dim > total - sum)
        lines_.fail(name, ": cone ", cone, " of dimension ", dim, " makes the cones take ",
                    sum + dim, " scalars, more than the ", total, " declared");
      sum += dim;
      chunk.dim = static_cast<Index>(dim);
      chunks.push_back(chunk);
    }
    if (sum != total)
      lines_.fail(name, ": the cones take ", sum, " scalars but ", total, " were declared");
  }

  void read_int() {
    expect_line(1, "the number of integer variables");
    const long long n = count(0, "number of integer variables");
    if (n > 0)
      lines_.fail("integer variables are not supported (INT declares ", n, ")");
  }

  /// Sizes are fixed once the first data section starts: lay out our variables.
  void finish_structure() {
    long long total = scalar_vars_;
    for (Index order : psd_var_orders_) {
      psd_var_offsets_.push_back(static_cast<Index>(total));
      total += static_cast<long long>(order) * (order + 1) / 2;
      if (total > max_size_)
        lines_.fail("the problem has more than ", max_size_,
                    " variables in all (CbfReadOptions::max_size)");
    }
    long long con_svec = 0;
    for (Index order : psd_con_orders_) {
      psd_con_offsets_.push_back(static_cast<Index>(con_svec));
      con_svec += static_cast<long long>(order) * (order + 1) / 2;
      if (con_svec > max_size_)
        lines_.fail("the PSDCON blocks take more than ", max_size_,
                    " rows in all (CbfReadOptions::max_size)");
    }
    variables_ = static_cast<Index>(total);
    q_.assign(static_cast<std::size_t>(variables_), 0.0);
    b_con_.assign(static_cast<std::size_t>(cbf_rows_), 0.0);
    d_.assign(static_cast<std::size_t>(con_svec), 0.0);
  }

  /// Duplicate coordinates are summed; a sum that overflows is bad data.
  void add(double& target, double value) const {
    target += value;
    if (!std::isfinite(target))
      lines_.fail(cbf_section_name(section_), ": the entries given for this coordinate add up "
                  "to a value that is not finite");
  }

  // ---- data --------------------------------------------------------------------------------

  void read_objfcoord() {
    const long long n = entry_count();
    for (long long e = 0; e < n; ++e) {
      expect_line(4, "an entry 'matrix row column value'");
      const Index j = index(0, "PSD variable", static_cast<long long>(psd_var_orders_.size()),
                            "PSD variables");
      Index k, l;
      matrix_coordinate(1, 2, psd_var_orders_[j], k, l);
      add(q_[psd_var_offsets_[j] + svec_index(psd_var_orders_[j], k, l)],
          svec_coefficient(3, k, l, "value"));
    }
  }

  void read_objacoord() {
    const long long n = entry_count();
    for (long long e = 0; e < n; ++e) {
      expect_line(2, "an entry 'variable value'");
      const Index j = index(0, "variable", scalar_vars_, "scalar variables");
      add(q_[j], real<double>(1, "value"));
    }
  }

  void read_objbcoord() {
    expect_line(1, "the objective constant");
    constant_ = real<double>(0, "objective constant");
  }

  void read_fcoord() {
    const long long n = entry_count();
    for (long long e = 0; e < n; ++e) {
      expect_line(5, "an entry 'constraint matrix row column value'");
      const Index i = index(0, "constraint", cbf_rows_, "CON rows");
      const Index j = index(1, "PSD variable", static_cast<long long>(psd_var_orders_.size()),
                            "PSD variables");
      Index k, l;
      matrix_coordinate(2, 3, psd_var_orders_[j], k, l);
      a_con_.emplace_back(i, psd_var_offsets_[j] + svec_index(psd_var_orders_[j], k, l),
                          svec_coefficient(4, k, l, "value"));
    }
  }

  void read_acoord() {
    const long long n = entry_count();
    for (long long e = 0; e < n; ++e) {
      expect_line(3, "an entry 'constraint variable value'");
      const Index i = index(0, "constraint", cbf_rows_, "CON rows");
      const Index j = index(1, "variable", scalar_vars_, "scalar variables");
      a_con_.emplace_back(i, j, real<double>(2, "value"));
    }
  }

  void read_bcoord() {
    const long long n = entry_count();
    for (long long e = 0; e < n; ++e) {
      expect_line(2, "an entry 'constraint value'");
      const Index i = index(0, "constraint", cbf_rows_, "CON rows");
      add(b_con_[i], real<double>(1, "value"));
    }
  }

  void read_hcoord() {
    const long long n = entry_count();
    for (long long e = 0; e < n; ++e) {
      expect_line(5, "an entry 'psdconstraint variable row column value'");
      const Index i = index(0, "PSD constraint", static_cast<long long>(psd_con_orders_.size()),
                            "PSD constraints");
      const Index j = index(1, "variable", scalar_vars_, "scalar variables");
      Index k, l;
      matrix_coordinate(2, 3, psd_con_orders_[i], k, l);
      h_.emplace_back(psd_con_offsets_[i] + svec_index(psd_con_orders_[i], k, l), j,
                      svec_coefficient(4, k, l, "value"));
    }
  }

  void read_dcoord() {
    const long long n = entry_count();
    for (long long e = 0; e < n; ++e) {
      expect_line(4, "an entry 'psdconstraint row column value'");
      const Index i = index(0, "PSD constraint", static_cast<long long>(psd_con_orders_.size()),
                            "PSD constraints");
      Index k, l;
      matrix_coordinate(1, 2, psd_con_orders_[i], k, l);
      add(d_[psd_con_offsets_[i] + svec_index(psd_con_orders_[i], k, l)],
          svec_coefficient(3, k, l, "value"));
    }
  }

  // ---- assembly ----------------------------------------------------------------------------

  CbfModel assemble() {
    CbfModel model;
    ConicProblem& p = model.problem;
    model.maximize = maximize_;
    model.scalar_variables = static_cast<Index>(scalar_vars_);
    model.psd_variable_orders = psd_var_orders_;
    model.psd_variable_offsets = psd_var_offsets_;

    // Row layout, counted in long long: the total is checked before anything is sized by it.
    long long rows = 0;
    std::vector<Index> con_row(static_cast<std::size_t>(cbf_rows_), -1);
    std::vector<double> con_sign(static_cast<std::size_t>(cbf_rows_), 0.0);
    {
      Index r = 0;
      for (const CbfChunk& c : con_chunks_) {
        for (Index t = 0; t < c.dim; ++t, ++r) {
          if (c.free) continue;
          con_row[r] = static_cast<Index>(rows++);
          con_sign[r] = c.negative ? -1.0 : 1.0;
        }
        if (!c.free) p.cones.push_back({c.kind, c.dim});
      }
    }
    long long var_rows = 0;
    for (const CbfChunk& c : var_chunks_)
      if (!c.free) var_rows += c.dim;
    const long long var_start = rows;
    rows += var_rows;
    const long long psd_con_start = rows;
    rows += static_cast<long long>(d_.size());
    const long long psd_var_start = rows;
    rows += variables_ - scalar_vars_;
    if (rows > max_size_)
      lines_.fail("the problem has ", rows, " rows in all, more than the limit ", max_size_,
                  " (CbfReadOptions::max_size)");

    // Our triplets replace the CBF ones in place: the CON entries are most of a large file.
    std::vector<Triplet> a = std::move(a_con_);
    std::size_t kept = 0;
    for (std::size_t e = 0; e < a.size(); ++e) {
      const Triplet& t = a[e];
      if (con_row[t.row()] >= 0)
        a[kept++] = Triplet(con_row[t.row()], t.col(), -con_sign[t.row()] * t.value());
    }
    a.resize(kept);
    a.reserve(kept + h_.size() + static_cast<std::size_t>(rows - var_start));
    Index r = static_cast<Index>(var_start);
    Index j = 0;
    for (const CbfChunk& c : var_chunks_) {
      if (!c.free) {
        for (Index t = 0; t < c.dim; ++t) a.emplace_back(r++, j + t, c.negative ? 1.0 : -1.0);
        p.cones.push_back({c.kind, c.dim});
      }
      j += c.dim;
    }
    for (const Triplet& t : h_)
      a.emplace_back(static_cast<Index>(psd_con_start) + t.row(), t.col(), -t.value());
    for (Index order : psd_con_orders_) p.cones.push_back(psd_cone(order));
    r = static_cast<Index>(psd_var_start);
    for (std::size_t k = 0; k < psd_var_orders_.size(); ++k) {
      const Index size = psd_var_orders_[k] * (psd_var_orders_[k] + 1) / 2;
      for (Index t = 0; t < size; ++t) a.emplace_back(r++, psd_var_offsets_[k] + t, -1.0);
      p.cones.push_back(psd_cone(psd_var_orders_[k]));
    }

    const Index m = static_cast<Index>(rows);
    p.A.resize(m, variables_);
    p.A.setFromTriplets(a.begin(), a.end());
    p.b = Vector::Zero(m);
    for (std::size_t i = 0; i < con_row.size(); ++i)
      if (con_row[i] >= 0) p.b[con_row[i]] = con_sign[i] * b_con_[i];
    for (std::size_t i = 0; i < d_.size(); ++i)
      p.b[static_cast<Index>(psd_con_start + static_cast<long long>(i))] = d_[i];
    p.q = Vector::Zero(variables_);
    for (Index i = 0; i < variables_; ++i) p.q[i] = maximize_ ? -q_[i] : q_[i];
    p.objective_constant = maximize_ ? -constant_ : constant_;
    p.P.resize(variables_, variables_);

    // Duplicate coordinates are summed, which may overflow to infinity: report it as bad data.
    try {
      p.validate();
    } catch (const Error& e) {
      lines_.fail("the data does not form a valid problem: ", e.what());
    }
    model.constraint_rows = std::move(con_row);
    for (std::size_t k = 0; k < psd_con_offsets_.size(); ++k)
      model.psd_constraint_rows.push_back(static_cast<Index>(psd_con_start) + psd_con_offsets_[k]);
    return model;
  }

  CbfLines lines_;
  long long max_size_;
  CbfSection section_ = CbfSection::Ver;
  long long seen_[static_cast<int>(CbfSection::Count)];
  long long data_started_ = 0;

  bool maximize_ = false;
  long long scalar_vars_ = 0;
  long long cbf_rows_ = 0;
  std::vector<CbfChunk> var_chunks_, con_chunks_;
  std::vector<Index> psd_var_orders_, psd_con_orders_;
  std::vector<Index> psd_var_offsets_, psd_con_offsets_;
  Index variables_ = 0;

  std::vector<double> q_, b_con_, d_;
  double constant_ = 0;
  std::vector<Triplet> a_con_;  ///< (CBF CON row, our variable, CBF coefficient)
  std::vector<Triplet> h_;      ///< (svec row within the PSDCON rows, scalar variable, svec(H))
};

}  // namespace detail

/// Parses a CBF problem from a stream, keeping the objective sense and the row maps.
/// @param in           the CBF text
/// @param source_name  the name used in error messages (e.g. the file path)
/// @param options      limits of the reader (CbfReadOptions::max_size)
/// @throws Error "<source_name>: line N: ..." on any malformed input
inline CbfModel parse_cbf_model(std::istream& in, const std::string& source_name,
                                const CbfReadOptions& options = {}) {
  return detail::CbfParser(in, source_name, options).parse();
}

/// Reads a CBF file, keeping the objective sense and the row maps.
/// @throws Error if the file cannot be opened or is malformed (message names path and line)
inline CbfModel read_cbf_model(const std::string& path, const CbfReadOptions& options = {}) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(detail::concat("cannot open CBF file '", path, "' for reading"));
  return parse_cbf_model(in, path, options);
}

/// Parses a CBF problem from a stream into our minimisation form (an OBJSENSE MAX objective is
/// negated: use parse_cbf_model to know). @throws Error "<source_name>: line N: ..."
inline ConicProblem parse_cbf(std::istream& in, const std::string& source_name,
                              const CbfReadOptions& options = {}) {
  return parse_cbf_model(in, source_name, options).problem;
}

/// Reads a CBF file into our minimisation form (an OBJSENSE MAX objective is negated: use
/// read_cbf_model to know). @throws Error naming the path and line
inline ConicProblem read_cbf(const std::string& path, const CbfReadOptions& options = {}) {
  return read_cbf_model(path, options).problem;
}

}  // namespace coneflow
