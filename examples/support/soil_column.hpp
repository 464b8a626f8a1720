#pragma once
/// @file
/// The soil column of the paper's section 5.2, set up once for
/// examples/column_collapse and bench/step: its geometry and material data, the box mesh nearest
/// to an element count, the boundary conditions, gravity and the K0-geostatic initial stress.
/// A helper of the examples and benchmarks, not part of the library.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include "coneflow/core/types.hpp"
#include "coneflow/fem/dirichlet.hpp"
#include "coneflow/fem/fe_space.hpp"
#include "coneflow/fem/incremental_solver.hpp"
#include "coneflow/mesh/box.hpp"
#include "coneflow/pfem/rigid_wall.hpp"

namespace coneflow::examples {

/// The column's data: 4 m (x) x 0.5 m (y) x 2 m (z); rho = 1850 kg/m^3, g = 9.81 m/s^2,
/// E = 1.8 MPa, nu = 0.3.
namespace soil_column {
constexpr double kLength = 4.0, kWidth = 0.5, kHeight = 2.0;  // [m]
constexpr double kDensity = 1850, kGravity = 9.81;             // [kg/m^3], [m/s^2]
constexpr double kYoung = 1.8e6, kPoisson = 0.3;               // [Pa], [-]
}  // namespace soil_column

/// Cells of the column's box mesh along x, y, z (6 tetrahedra per cell).
struct ColumnCells {
  Index nx = 1, ny = 1, nz = 1;
  long elements() const { return 6L * nx * ny * nz; }
};

/// The box mesh whose element count is nearest to `target` tetrahedra among meshes whose cells
/// have an aspect ratio (longest / shortest edge of the cell box) of at most 2; ties go to the
/// more cubic. Searched exhaustively (up to 128 x 16 x 64 cells): cheap next to any solve.
inline ColumnCells column_cells(long target) {
  using namespace soil_column;
  ColumnCells best;
  double best_err = 1e300, best_aspect = 1e300;
  for (Index ny = 1; ny <= 16; ++ny)
    for (Index nz = 1; nz <= 64; ++nz)
      for (Index nx = 1; nx <= 128; ++nx) {
        const double h[3] = {kLength / nx, kWidth / ny, kHeight / nz};
        const double aspect = std::max({h[0], h[1], h[2]}) / std::min({h[0], h[1], h[2]});
        if (aspect > 2.0 + 1e-12) continue;
        const ColumnCells c{nx, ny, nz};
        const double err = std::abs(static_cast<double>(c.elements() - target));
        if (err < best_err || (err == best_err && aspect < best_aspect)) {
          best = c;
          best_err = err;
          best_aspect = aspect;
        }
      }
  return best;
}

/// The column's box mesh [0, 4] x [0, 0.5] x [0, 2] m with `c` cells as an FeSpace of `Order`.
template <class Order>
FeSpace<Order> column_space(const ColumnCells& c) {
  using namespace soil_column;
  return make_fe_space<Order>(box_mesh(Eigen::Vector3d(0, 0, 0),
                                       Eigen::Vector3d(kLength, kWidth, kHeight), c.nx, c.ny, c.nz));
}

/// The column released at t = 0: x = 0 and z = 0 clamped, y = 0 and y = 0.5 m rollers, x = 4 m and
/// the top free; gravity rho g downwards [N/m^3]. `body` is built on column_space().
template <class Order, class Yield, class Backend>
void set_up_column(IncrementalSolver<Order, Yield, Backend>& body) {
  using namespace soil_column;
  auto& bc = body.dirichlet();
  const auto& space = body.space();
  add_clamp(bc, space, 0, 0.0);
  add_clamp(bc, space, 2, 0.0);
  add_roller(bc, space, 1, 0.0);
  add_roller(bc, space, 1, kWidth);
  body.set_body_force(Eigen::Vector3d(0, 0, -kDensity * kGravity));
}

/// The column at rest under its own weight: at every stress node sigma_zz = -rho g (H - z),
/// sigma_xx = sigma_yy = k0 sigma_zz, no shear [Pa] (k0: earth pressure coefficient at rest).
template <class Order, class Yield, class Backend>
void set_geostatic_stress(IncrementalSolver<Order, Yield, Backend>& body, double k0) {
  using namespace soil_column;
  const auto& space = body.space();
  for (Index e = 0; e < space.num_elements(); ++e) {
    const auto x = space.element_vertices(e);
    auto& s = body.state().stress[static_cast<std::size_t>(e)];
    s.setZero();
    for (int v = 0; v < Order::stress_nodes; ++v) {
      const double szz = -kDensity * kGravity * (kHeight - x(v, 2));
      s[6 * v + 0] = k0 * szz;
      s[6 * v + 1] = k0 * szz;
      s[6 * v + 2] = szz;
    }
  }
}

/// The column's walls for a PFEM Simulation, as planes (re-applied to every new mesh): the base
/// z = 0 and the back x = 0 no-slip (the paper's fixed surfaces; the base reaches beyond the
/// column, so soil that runs out is held on it), the faces y = 0 and y = 0.5 m rollers (the
/// paper's rollers).
inline std::vector<RigidWall> column_walls() {
  using namespace soil_column;
  return {plane_wall("base", {0, 0, 0}, {0, 0, 1}, WallKind::NoSlip),
          plane_wall("back", {0, 0, 0}, {1, 0, 0}, WallKind::NoSlip),
          plane_wall("front", {0, 0, 0}, {0, 1, 0}, WallKind::Roller),
          plane_wall("rear", {0, kWidth, 0}, {0, -1, 0}, WallKind::Roller)};
}

/// The geostatic stress at x [Pa]: sigma_zz = -rho g (H - z), sigma_xx = sigma_yy = k0 sigma_zz.
inline Eigen::Matrix<double, 6, 1> column_geostatic_stress(const Eigen::Vector3d& x, double k0) {
  using namespace soil_column;
  Eigen::Matrix<double, 6, 1> s = Eigen::Matrix<double, 6, 1>::Zero();
  s[2] = -kDensity * kGravity * (kHeight - x[2]);
  s[0] = s[1] = k0 * s[2];
  return s;
}

}  // namespace coneflow::examples
