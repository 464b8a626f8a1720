// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// The YieldCone concept: what a material type must provide so that the step builder can impose
/// its yield condition at every stress node as a conic constraint. See docs/concepts/yield_cone.md.
///
/// A model Y provides (one stress node; fixed sizes, so nothing allocates per node):
///
///     static constexpr int rows;          // cone rows per node (>= 0)
///     static constexpr int extra;         // extra local variables xi per node (>= 0; > 0 only
///                                          // with rows > 0)
///     static constexpr std::array<ConeSpec, N> cone_layout();   // the node's cones in row order,
///                                          // rows summing to `rows`
///     static constexpr const char* name;
///     Eigen::Matrix<double, 6, 6> compliance() const;           // elastic, 1/Pa
///     void node_map(const NodeContext&, Eigen::Matrix<double, rows, 6>& H_stress,
///                   Eigen::Matrix<double, rows, extra>& H_extra,
///                   Eigen::Matrix<double, rows, 1>& d) const;
///     void extra_cost(const NodeContext&, Eigen::Matrix<double, extra, extra>& P,
///                     Eigen::Matrix<double, extra, 1>& q) const;
///     double yield_function(const Eigen::Matrix<double, 6, 1>& sigma) const;   // <= 0 admissible
///     double utilisation(const Eigen::Matrix<double, 6, 1>& sigma) const;      // 0 .. 1 on surface
///
/// The node's condition is s = H_stress sigma + H_extra xi + d in K(cone_layout()), with the
/// objective term 1/2 xi' P xi + q' xi (already multiplied by the node's weight).
///
/// Optional: `static constexpr bool has_strength;` whether utilisation() is a meaningful bound
/// (yield_cone_has_strength; default rows > 0). A type whose cone bounds no stress declares it
/// false (Newtonian: its utilisation is +infinity for any shear).

#include <array>
#include <iterator>
#include <type_traits>
#include <utility>

#include <Eigen/Core>

#include "coneflow/conic/cone.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/material/node_context.hpp"

namespace coneflow {

namespace detail {

/// ConeSpec::rows() as a constant expression (ConeSpec's own member is not constexpr).
constexpr Index constexpr_cone_rows(const ConeSpec& c) {
  return c.kind == ConeKind::PositiveSemidefinite ? c.dim * (c.dim + 1) / 2 : c.dim;
}

/// Rows taken by a cone layout (any range of ConeSpec), usable in constant expressions.
template <class Layout>
constexpr Index constexpr_layout_rows(const Layout& layout) {
  Index total = 0;
  for (const ConeSpec& c : layout) total += constexpr_cone_rows(c);
  return total;
}

template <class T>
using remove_cvref_t = std::remove_cv_t<std::remove_reference_t<T>>;

template <class Y, class = void>
struct yc_has_rows : std::false_type {};
template <class Y>
struct yc_has_rows<Y, std::void_t<decltype(Y::rows)>>
    : std::bool_constant<std::is_same_v<remove_cvref_t<decltype(Y::rows)>, int>> {};

template <class Y, class = void>
struct yc_has_extra : std::false_type {};
template <class Y>
struct yc_has_extra<Y, std::void_t<decltype(Y::extra)>>
    : std::bool_constant<std::is_same_v<remove_cvref_t<decltype(Y::extra)>, int>> {};

template <class Y, bool = yc_has_rows<Y>::value && yc_has_extra<Y>::value>
struct yc_sizes_valid : std::false_type {};
template <class Y>
struct yc_sizes_valid<Y, true>
    : std::bool_constant<(Y::rows >= 0 && Y::extra >= 0 && (Y::extra == 0 || Y::rows > 0))> {};

// cone_layout() must be a constant expression whose elements are ConeSpec.
template <class Y, class = void>
struct yc_has_layout : std::false_type {};
template <class Y>
struct yc_has_layout<
    Y, std::void_t<std::integral_constant<Index, constexpr_layout_rows(Y::cone_layout())>,
                   std::enable_if_t<std::is_same_v<
                       remove_cvref_t<decltype(*std::begin(Y::cone_layout()))>, ConeSpec>>>>
    : std::true_type {};

template <class Y, bool = yc_has_layout<Y>::value && yc_sizes_valid<Y>::value>
struct yc_layout_matches_rows : std::false_type {};
template <class Y>
struct yc_layout_matches_rows<Y, true>
    : std::bool_constant<constexpr_layout_rows(Y::cone_layout()) == Y::rows> {};

template <class Y, class = void>
struct yc_has_compliance : std::false_type {};
template <class Y>
struct yc_has_compliance<Y, std::void_t<decltype(std::declval<const Y&>().compliance())>>
    : std::is_convertible<decltype(std::declval<const Y&>().compliance()),
                          Eigen::Matrix<double, 6, 6>> {};

template <class Y, class = void>
struct yc_node_map_call : std::false_type {};
template <class Y>
struct yc_node_map_call<
    Y, std::void_t<decltype(std::declval<const Y&>().node_map(
           std::declval<const NodeContext&>(), std::declval<Eigen::Matrix<double, Y::rows, 6>&>(),
           std::declval<Eigen::Matrix<double, Y::rows, Y::extra>&>(),
           std::declval<Eigen::Matrix<double, Y::rows, 1>&>()))>> : std::true_type {};
// Only form Eigen types of the declared sizes once they are known to be valid (a negative size
// would be a hard error inside Eigen, not a clean `false`).
template <class Y, bool = yc_sizes_valid<Y>::value>
struct yc_has_node_map : std::false_type {};
template <class Y>
struct yc_has_node_map<Y, true> : yc_node_map_call<Y> {};

template <class Y, class = void>
struct yc_extra_cost_call : std::false_type {};
template <class Y>
struct yc_extra_cost_call<
    Y, std::void_t<decltype(std::declval<const Y&>().extra_cost(
           std::declval<const NodeContext&>(),
           std::declval<Eigen::Matrix<double, Y::extra, Y::extra>&>(),
           std::declval<Eigen::Matrix<double, Y::extra, 1>&>()))>> : std::true_type {};
template <class Y, bool = yc_sizes_valid<Y>::value>
struct yc_has_extra_cost : std::false_type {};
template <class Y>
struct yc_has_extra_cost<Y, true> : yc_extra_cost_call<Y> {};

template <class Y, class = void>
struct yc_has_yield_function : std::false_type {};
template <class Y>
struct yc_has_yield_function<Y, std::void_t<decltype(std::declval<const Y&>().yield_function(
                                    std::declval<const Eigen::Matrix<double, 6, 1>&>()))>>
    : std::is_convertible<decltype(std::declval<const Y&>().yield_function(
                              std::declval<const Eigen::Matrix<double, 6, 1>&>())),
                          double> {};

template <class Y, class = void>
struct yc_has_utilisation : std::false_type {};
template <class Y>
struct yc_has_utilisation<Y, std::void_t<decltype(std::declval<const Y&>().utilisation(
                                 std::declval<const Eigen::Matrix<double, 6, 1>&>()))>>
    : std::is_convertible<decltype(std::declval<const Y&>().utilisation(
                              std::declval<const Eigen::Matrix<double, 6, 1>&>())),
                          double> {};

template <class Y, class = void>
struct yc_has_name : std::false_type {};
template <class Y>
struct yc_has_name<Y, std::void_t<decltype(Y::name)>>
    : std::is_convertible<decltype(Y::name), const char*> {};

}  // namespace detail

/// True when Y models YieldCone (C++17 detection idiom): every member of the contract above is
/// present with the right signature, the sizes are >= 0 and cone_layout() is a constant
/// expression whose cones take exactly `rows` rows.
template <class Y>
struct is_yield_cone
    : std::bool_constant<
          detail::yc_sizes_valid<Y>::value && detail::yc_layout_matches_rows<Y>::value &&
          detail::yc_has_compliance<Y>::value && detail::yc_has_node_map<Y>::value &&
          detail::yc_has_extra_cost<Y>::value && detail::yc_has_yield_function<Y>::value &&
          detail::yc_has_utilisation<Y>::value && detail::yc_has_name<Y>::value> {};

/// is_yield_cone<Y>::value.
template <class Y>
inline constexpr bool is_yield_cone_v = is_yield_cone<Y>::value;

namespace detail {
template <class Y, class = void>
struct yc_declared_strength : std::bool_constant<(Y::rows > 0)> {};
template <class Y>
struct yc_declared_strength<Y, std::void_t<decltype(Y::has_strength)>>
    : std::bool_constant<Y::has_strength> {};
}  // namespace detail

/// True when yield cone Y has a strength at all, i.e. utilisation() (0 at no shear, 1 on the yield
/// surface) means something: Y::has_strength where Y declares it, otherwise Y::rows > 0. False
/// for Elastic (no cone rows) and Newtonian (a fluid without yield stress, which declares it).
/// A compile-time property of the type: a Bingham built with tau_y = 0 still counts as having
/// one (use Newtonian for that fluid).
template <class Y>
struct yield_cone_has_strength : detail::yc_declared_strength<Y> {};

/// yield_cone_has_strength<Y>::value.
template <class Y>
inline constexpr bool yield_cone_has_strength_v = yield_cone_has_strength<Y>::value;

/// Compile-time check with one readable message per missing piece:
/// `static_assert(coneflow::check_yield_cone<MyCone>());` (also usable inside templates that take
/// a yield cone, to turn a wall of substitution errors into a sentence).
template <class Y>
constexpr bool check_yield_cone() {
  static_assert(detail::yc_has_rows<Y>::value,
                "YieldCone: the type must declare `static constexpr int rows` (cone rows per node)");
  static_assert(detail::yc_has_extra<Y>::value,
                "YieldCone: the type must declare `static constexpr int extra` (extra local "
                "variables per node, may be 0)");
  static_assert(detail::yc_sizes_valid<Y>::value,
                "YieldCone: rows and extra must be >= 0, and extra variables need cone rows "
                "(extra > 0 requires rows > 0: a variable in no cone never meets the stress)");
  static_assert(detail::yc_has_layout<Y>::value,
                "YieldCone: the type must provide `static constexpr std::array<ConeSpec, N> "
                "cone_layout()` (a constant expression)");
  static_assert(detail::yc_layout_matches_rows<Y>::value,
                "YieldCone: the cones of cone_layout() must take exactly `rows` rows");
  static_assert(detail::yc_has_compliance<Y>::value,
                "YieldCone: the type must provide `Eigen::Matrix<double, 6, 6> compliance() const`");
  static_assert(detail::yc_has_node_map<Y>::value,
                "YieldCone: the type must provide `void node_map(const NodeContext&, "
                "Eigen::Matrix<double, rows, 6>& H_stress, Eigen::Matrix<double, rows, extra>& "
                "H_extra, Eigen::Matrix<double, rows, 1>& d) const`");
  static_assert(detail::yc_has_extra_cost<Y>::value,
                "YieldCone: the type must provide `void extra_cost(const NodeContext&, "
                "Eigen::Matrix<double, extra, extra>& P, Eigen::Matrix<double, extra, 1>& q) const`");
  static_assert(detail::yc_has_yield_function<Y>::value,
                "YieldCone: the type must provide `double yield_function(const "
                "Eigen::Matrix<double, 6, 1>& sigma) const`");
  static_assert(detail::yc_has_utilisation<Y>::value,
                "YieldCone: the type must provide `double utilisation(const Eigen::Matrix<double, "
                "6, 1>& sigma) const`");
  static_assert(detail::yc_has_name<Y>::value,
                "YieldCone: the type must declare `static constexpr const char* name`");
  return is_yield_cone_v<Y>;
}

#if defined(__cpp_concepts) && __cpp_concepts >= 201907L
/// C++20 spelling of is_yield_cone: `template <coneflow::YieldCone Y> ...`.
template <class Y>
concept YieldCone = is_yield_cone_v<Y>;
#endif

/// Fixed-size per-node blocks of a yield cone Y, as node_map and extra_cost fill them.
/// @{
template <class Y>
using NodeStressMap = Eigen::Matrix<double, Y::rows, 6>;
template <class Y>
using NodeExtraMap = Eigen::Matrix<double, Y::rows, Y::extra>;
template <class Y>
using NodeOffset = Eigen::Matrix<double, Y::rows, 1>;
template <class Y>
using NodeExtraHessian = Eigen::Matrix<double, Y::extra, Y::extra>;
template <class Y>
using NodeExtraGradient = Eigen::Matrix<double, Y::extra, 1>;
/// @}

}  // namespace coneflow
