// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// A wall-clock stopwatch used for the time splits reported by solvers.

#include <chrono>

namespace coneflow {

/// Wall-clock stopwatch; `seconds()` is the time since construction or the last `restart()`.
class Timer {
 public:
  Timer() : start_(Clock::now()) {}
  void restart() { start_ = Clock::now(); }  ///< starts again from zero
  /// Seconds since construction or the last restart().
  double seconds() const {
    return std::chrono::duration<double>(Clock::now() - start_).count();
  }

 private:
  using Clock = std::chrono::steady_clock;
  Clock::time_point start_;
};

}  // namespace coneflow
