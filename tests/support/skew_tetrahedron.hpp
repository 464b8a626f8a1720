#pragma once
// A generic, well-shaped but non-symmetric tetrahedron (volume 0.2125) shared by the element
// tests (tests/fem/fem.test.cpp, tests/fem/curved.test.cpp).

#include "coneflow/fem/tet_geometry.hpp"

namespace coneflow::test {

inline TetVertices skew_tetrahedron() {
  TetVertices x;
  x << 0.1, -0.2, 0.05,  //
      1.3, 0.1, -0.1,    //
      0.2, 1.1, 0.2,     //
      0.3, 0.25, 0.95;
  return x;
}

}  // namespace coneflow::test
