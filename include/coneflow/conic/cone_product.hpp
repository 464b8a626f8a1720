// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The product cone K = K_1 x ... x K_p over all rows, as the interior-point method sees it.

#include <algorithm>
#include <atomic>
#include <limits>
#include <vector>

#include "coneflow/conic/cone.hpp"
#include "coneflow/conic/nonnegative_cone.hpp"
#include "coneflow/conic/psd_cone.hpp"
#include "coneflow/conic/second_order_cone.hpp"
#include "coneflow/core/error.hpp"

namespace coneflow {
namespace detail {

/// The product of the problem's cones. Zero cones carry no scaling (their s is 0 and their rows
/// enter the KKT matrix as hard equalities); rotated second-order cones must have been mapped to
/// second-order cones beforehand (see interior_point.hpp).
class ConeProduct {
 public:
  ConeProduct() = default;
  explicit ConeProduct(const std::vector<ConeSpec>& cones) {
    Index offset = 0;
    for (const ConeSpec& c : cones) {
      switch (c.kind) {
        case ConeKind::Zero: zero_.push_back({offset, c.dim}); break;
        case ConeKind::Nonnegative: nonneg_.emplace_back(offset, c.dim); break;
        case ConeKind::SecondOrder: soc_.emplace_back(offset, c.dim); break;
        case ConeKind::PositiveSemidefinite: psd_.emplace_back(offset, c.dim); break;
        case ConeKind::RotatedSecondOrder:
          throw Error("internal: rotated cones must be mapped to second-order cones first");
      }
      offset += c.rows();
    }
    rows_ = offset;
    is_zero_row_.assign(static_cast<std::size_t>(rows_), 0);
    for (const auto& z : zero_)
      for (Index i = 0; i < z.dim; ++i) is_zero_row_[static_cast<std::size_t>(z.offset + i)] = 1;
  }

  struct ZeroBlock {
    Index offset, dim;
  };

  Index rows() const { return rows_; }
  bool is_zero_row(Index i) const { return is_zero_row_[static_cast<std::size_t>(i)] != 0; }
  const std::vector<ZeroBlock>& zero_blocks() const { return zero_; }

  /// Calls f(cone) for every cone that has a scaling (nonnegative, second-order, PSD).
  template <class F>
  void for_each(F&& f) {
    for (auto& c : nonneg_) f(c);
    for (auto& c : soc_) f(c);
    for (auto& c : psd_) f(c);
  }
  template <class F>
  void for_each(F&& f) const {
    for (const auto& c : nonneg_) f(c);
    for (const auto& c : soc_) f(c);
    for (const auto& c : psd_) f(c);
  }

  /// From this many cones of one kind on, the per-cone operations below (scalings, products,
  /// step lengths) run over the OpenMP threads; fewer run serially, where a parallel region's
  /// start-up would cost as much as the work. Each cone writes only its own rows and state, so
  /// the results do not depend on the thread count (tests/conic/cone_product.test.cpp).
  static constexpr Index kParallelCones = 1024;

  /// for_each with the cones of each kind split over the threads (f must be safe to call on
  /// different cones at once).
  template <class F>
  void parallel_for_each(F&& f) {
    parallel_over(nonneg_, f);
    parallel_over(soc_, f);
    parallel_over(psd_, f);
  }
  template <class F>
  void parallel_for_each(F&& f) const {
    parallel_over(nonneg_, f);
    parallel_over(soc_, f);
    parallel_over(psd_, f);
  }

  /// Names one scaled cone: its kind (Nonnegative, SecondOrder or PositiveSemidefinite) and its
  /// position among the cones of that kind. Lets a caller (CondensedKkt) reach the cones of one
  /// block from parallel code without visiting all of them.
  struct ConeRef {
    ConeKind kind = ConeKind::Nonnegative;
    Index index = 0;
    Index offset = 0;  ///< first row of the cone
    Index rows = 0;    ///< rows of the cone
  };

  /// The scaled cones in for_each order.
  std::vector<ConeRef> cone_refs() const {
    std::vector<ConeRef> refs;
    for (std::size_t i = 0; i < nonneg_.size(); ++i)
      refs.push_back({ConeKind::Nonnegative, static_cast<Index>(i), nonneg_[i].offset, nonneg_[i].dim});
    for (std::size_t i = 0; i < soc_.size(); ++i)
      refs.push_back({ConeKind::SecondOrder, static_cast<Index>(i), soc_[i].offset, soc_[i].dim});
    for (std::size_t i = 0; i < psd_.size(); ++i)
      refs.push_back({ConeKind::PositiveSemidefinite, static_cast<Index>(i), psd_[i].offset, psd_[i].rows});
    return refs;
  }

  /// Calls f(cone) for the one cone `ref` names (thread-safe for const f).
  template <class F>
  void visit(const ConeRef& ref, F&& f) const {
    switch (ref.kind) {
      case ConeKind::Nonnegative: f(nonneg_[static_cast<std::size_t>(ref.index)]); break;
      case ConeKind::SecondOrder: f(soc_[static_cast<std::size_t>(ref.index)]); break;
      default: f(psd_[static_cast<std::size_t>(ref.index)]); break;
    }
  }

  /// Degree nu of the cone (zero cones contribute nothing): mu = s'z / nu.
  double degree() const {
    double d = 0;
    for_each([&](const auto& c) { d += c.degree(); });
    return d;
  }


  /// Writes the identity element e (zero on zero-cone rows).
  void identity(Vector& e) const {
    e.setZero(rows_);
    for_each([&](const auto& c) { c.identity(e.data() + c.offset); });
  }

  /// Moves x into the interior: x += (1 + max(0, -margin)) e on every cone whose margin is
  /// <= 1e-8 (Clarabel-like shift). Zero-cone rows are set to 0 when `zero_rows_to_zero` (for s),
  /// left alone otherwise (for z, free there).
  void shift_to_interior(Vector& x, bool zero_rows_to_zero) const {
    for_each([&](const auto& c) {
      const double m = c.margin(x.data() + c.offset);
      if (!(m > 1e-8)) c.add_identity(x.data() + c.offset, 1 + std::max(0.0, -m));
    });
    if (zero_rows_to_zero)
      for (const auto& z : zero_) x.segment(z.offset, z.dim).setZero();
  }

  /// Sets every scaling to the identity (H = I), for the starting point's KKT system.
  void set_identity_scaling() {
    for_each([](auto& c) { c.set_identity_scaling(); });
  }

  bool update_scaling(const Vector& s, const Vector& z) {
    // A cone that fails clears the flag; atomic because cones on several threads may.
    std::atomic<bool> ok{true};
    parallel_for_each([&](auto& c) {
      if (!c.update_scaling(s.data() + c.offset, z.data() + c.offset))
        ok.store(false, std::memory_order_relaxed);
    });
    return ok.load();
  }

  void lambda(Vector& out) const {
    prepare_output(out);
    parallel_for_each([&](const auto& c) {
      out.segment(c.offset, rows_of(c)) = c.lambda;
    });
  }

/// Defines `void name(const Vector& x, Vector& y) const`: y = the cones' own map `name` applied
/// to x, cone by cone on each cone's rows (x, y of size rows(); y sized here), the cones in
/// parallel. It writes the five scaling maps below: mul_w (y = W x), mul_wt (W' x), mul_winv
/// (W^-1 x), mul_winvt (W^-T x) for the Nesterov-Todd scaling W of the last update_scaling, and
/// lambda_inv_circ (y solves lambda o y = x, o the cone's Jordan product). A macro because the
/// five differ only in the member they call; undefined again right after them.
#define CONEFLOW_CONE_MAP(name)                                                     \
  void name(const Vector& x, Vector& y) const {                                     \
    prepare_output(y);                                                              \
    parallel_for_each([&](const auto& c) { c.name(x.data() + c.offset, y.data() + c.offset); }); \
  }
  CONEFLOW_CONE_MAP(mul_w)
  CONEFLOW_CONE_MAP(mul_wt)
  CONEFLOW_CONE_MAP(mul_winv)
  CONEFLOW_CONE_MAP(mul_winvt)
  CONEFLOW_CONE_MAP(lambda_inv_circ)
#undef CONEFLOW_CONE_MAP

  /// y = H x = W'W x, cone by cone, with W x in `wx`: mul_w then mul_wt, to the last bit, in one
  /// parallel pass (each cone's rows are still in cache for the second product). Zero-cone rows
  /// of y are 0; those of wx are left as they were.
  void mul_h(const Vector& x, Vector& wx, Vector& y) const {
    wx.resize(rows_);
    prepare_output(y);
    parallel_for_each([&](const auto& c) {
      c.mul_w(x.data() + c.offset, wx.data() + c.offset);
      c.mul_wt(wx.data() + c.offset, y.data() + c.offset);
    });
  }

  void circ(const Vector& x, const Vector& y, Vector& out) const {
    prepare_output(out);
    parallel_for_each([&](const auto& c) {
      c.circ(x.data() + c.offset, y.data() + c.offset, out.data() + c.offset);
    });
  }

  /// Largest alpha keeping x + alpha dx in K (zero-cone rows ignored).
  double step_length(const Vector& x, const Vector& dx) const {
    double a = std::numeric_limits<double>::infinity();
    auto over = [&](const auto& cones) {
      const Index count = static_cast<Index>(cones.size());
      double kind_min = std::numeric_limits<double>::infinity();
#pragma omp parallel for schedule(static) reduction(min : kind_min) if (count >= kParallelCones)
      for (Index i = 0; i < count; ++i) {
        const auto& c = cones[static_cast<std::size_t>(i)];
        kind_min = std::min(kind_min, c.step_length(x.data() + c.offset, dx.data() + c.offset));
      }
      a = std::min(a, kind_min);
    };
    over(nonneg_);
    over(soc_);
    over(psd_);
    return a;
  }

  static Index rows_of(const NonnegativeCone& c) { return c.dim; }
  static Index rows_of(const SecondOrderCone& c) { return c.dim; }
  static Index rows_of(const PsdCone& c) { return c.rows; }

 private:
  // Sizes an output of the per-cone maps above and zeroes its zero-cone rows; every cone writes
  // all of its own rows, so a full setZero would be one more serial pass over the vector.
  void prepare_output(Vector& y) const {
    if (y.size() != rows_) y.resize(rows_);
    for (const auto& z : zero_) y.segment(z.offset, z.dim).setZero();
  }

  template <class Cones, class F>
  static void parallel_over(Cones& cones, F& f) {
    const Index count = static_cast<Index>(cones.size());
#pragma omp parallel for schedule(static) if (count >= kParallelCones)
    for (Index i = 0; i < count; ++i) f(cones[static_cast<std::size_t>(i)]);
  }

  Index rows_ = 0;
  std::vector<ZeroBlock> zero_;
  std::vector<NonnegativeCone> nonneg_;
  std::vector<SecondOrderCone> soc_;
  std::vector<PsdCone> psd_;
  std::vector<char> is_zero_row_;
};

}  // namespace detail
}  // namespace coneflow
