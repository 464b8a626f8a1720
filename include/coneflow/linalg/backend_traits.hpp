// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Optional capabilities of a LinearBackend (docs/concepts/linear_backend.md), detected at
/// compile time so that callers use them where a backend has them and fall back where not.

#include <type_traits>
#include <utility>

#include "coneflow/core/types.hpp"

namespace coneflow {
namespace detail {

/// Whether B has set_parallel_solve(bool): a triangular solve that can run on the OpenMP threads
/// (backend::Supernodal).
template <class B, class = void>
struct has_parallel_solve : std::false_type {};
template <class B>
struct has_parallel_solve<B, std::void_t<decltype(std::declval<B&>().set_parallel_solve(true))>>
    : std::true_type {};

/// Whether B has solve_in_place(Matrix&): several right-hand sides in one pass over the factor
/// (backend::Supernodal).
template <class B, class = void>
struct has_multi_column_solve : std::false_type {};
template <class B>
struct has_multi_column_solve<
    B, std::void_t<decltype(std::declval<const B&>().solve_in_place(std::declval<Matrix&>()))>>
    : std::true_type {};

/// Whether B has stored_l(): the entries its factor stores, which each triangular solve reads
/// (backend::Supernodal). CondensedKkt counts the solves' memory traffic from it.
template <class B, class = void>
struct has_stored_factor_size : std::false_type {};
template <class B>
struct has_stored_factor_size<B, std::void_t<decltype(std::declval<const B&>().stored_l())>>
    : std::true_type {};

}  // namespace detail
}  // namespace coneflow
