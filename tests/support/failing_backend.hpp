#pragma once
// A LinearBackend whose factorisation always fails: a stand-in for a Schur complement the
// backend rejects, to test the interior-point method's switch to the generic KKT path
// (tests/conic/condensed.test.cpp, tests/fem/step.test.cpp).

#include "coneflow/core/types.hpp"

namespace coneflow {
namespace test {

/// LinearBackend (docs/concepts/linear_backend.md) that accepts any pattern and fails every
/// factorisation; solve_in_place is never reached after a failed factorize and does nothing.
struct FailingBackend {
  static constexpr const char* name = "failing";
  void analyze_pattern(const SparseMatrix&) {}
  bool factorize(const SparseMatrix&) { return false; }
  void solve_in_place(Vector&) const {}
};

}  // namespace test
}  // namespace coneflow
