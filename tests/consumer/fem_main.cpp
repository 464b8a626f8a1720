// A downstream program of the finite-element entry coneflow/fem.hpp (no CGAL needed): a unit cube
// meshed by box_mesh, whose volume must come back as 1.
#include <coneflow/fem.hpp>

#include <cmath>
#include <cstdio>

int main() {
  using namespace coneflow;
  const TetraMesh mesh = box_mesh(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1), 2, 2, 2);
  double volume = 0;
  for (Index e = 0; e < mesh.num_tetrahedra(); ++e) {
    const auto& t = mesh.tetrahedra[static_cast<std::size_t>(e)];
    const Eigen::Vector3d a = mesh.vertices.row(t[0]).transpose();
    const Eigen::Vector3d b = mesh.vertices.row(t[1]).transpose();
    const Eigen::Vector3d c = mesh.vertices.row(t[2]).transpose();
    const Eigen::Vector3d d = mesh.vertices.row(t[3]).transpose();
    volume += (b - a).cross(c - a).dot(d - a) / 6.0;
  }
  // A sum of 8 * 6 positive volumes of 1/48: exact up to a few ulps.
  if (std::abs(volume - 1.0) > 1e-14) {
    std::printf("consumer_fem: volume %.17g, expected 1\n", volume);
    return 1;
  }
  std::printf("consumer_fem: %d tetrahedra, volume 1: ok\n", static_cast<int>(mesh.num_tetrahedra()));
  return 0;
}
