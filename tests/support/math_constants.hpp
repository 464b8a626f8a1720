#pragma once
// Constants shared by the tests (one definition: an area's files are one unity translation unit).

namespace coneflow_test {

inline constexpr double kPi = 3.14159265358979323846;

}  // namespace coneflow_test
