#pragma once
// A box mesh with its interior vertices moved at random by up to a fifth of a cell along each
// axis: no element is axis-aligned and none is the regular split, so tests of patch
// reproduction, interpolation and point location do not pass by the mesh's symmetry.

#include <Eigen/Core>

#include "coneflow/mesh/box.hpp"

namespace coneflow {
namespace test {

/// box_mesh(lo, hi, nx, ny, nz) with each interior vertex displaced by 0.4 cell x U(-0.5, 0.5)
/// per axis, from a fixed linear congruential sequence (the same mesh on every platform).
inline TetraMesh distorted_box(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, Index nx,
                               Index ny, Index nz) {
  TetraMesh mesh = box_mesh(lo, hi, nx, ny, nz);
  const Eigen::Array3d cell = (hi - lo).array() / Eigen::Array3d(nx, ny, nz);
  unsigned seed = 12345;
  auto rnd = [&]() {
    seed = seed * 1103515245u + 12345u;
    return ((seed >> 8) & 0xFFFF) / 65535.0 - 0.5;
  };
  for (Index v = 0; v < mesh.num_vertices(); ++v) {
    const Eigen::Array3d x = mesh.vertices.row(v).transpose().array();
    const Eigen::Array3d margin = 1e-9 * cell;
    const bool interior = (x > lo.array() + margin).all() && (x < hi.array() - margin).all();
    if (interior) {
      const Eigen::RowVector3d r(rnd(), rnd(), rnd());
      mesh.vertices.row(v) += 0.4 * r.cwiseProduct(cell.matrix().transpose());
    }
  }
  return mesh;
}

}  // namespace test
}  // namespace coneflow
