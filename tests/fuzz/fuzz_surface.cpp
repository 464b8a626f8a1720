// libFuzzer target: the STL (ASCII and binary) and OBJ surface readers and the rigid body built
// from what they accept. Any input must give a surface that validates and a SurfaceShape (or
// an Error from its checks) whose queries return a finite gap and a unit normal, or throw
// coneflow::Error.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "coneflow/io/surface_reader.hpp"
#include "coneflow/mesh/surface_shape.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  // The first byte picks the format (STL or OBJ).
  coneflow::SurfaceFormat format = coneflow::SurfaceFormat::Stl;
  if (size > 0) {
    if (data[0] & 1) format = coneflow::SurfaceFormat::Obj;
    ++data;
    --size;
  }
  coneflow::SurfaceMesh mesh;
  try {
    mesh = coneflow::parse_surface(std::string(reinterpret_cast<const char*>(data), size), format,
                                   "fuzz");
  } catch (const coneflow::Error&) {
    return 0;
  }
  mesh.validate("fuzz");  // an accepted surface must be valid: an Error here escapes
  try {
    const coneflow::SurfaceShape shape(mesh, "fuzz");
    // A few queries around the first vertex: a finite gap and a unit normal for any surface
    // the shape accepted (coordinates large enough to overflow are the caller's concern).
    const Eigen::Vector3d v = mesh.vertices.row(0).transpose();
    if (v.cwiseAbs().maxCoeff() > 1e100) return 0;
    for (const Eigen::Vector3d& x : {Eigen::Vector3d(v + Eigen::Vector3d(0.1, 0.2, 0.3)),
                                     Eigen::Vector3d(v), Eigen::Vector3d(v - Eigen::Vector3d::Ones())}) {
      const coneflow::SurfacePoint s = shape.closest(x);
      if (!std::isfinite(s.gap) || !s.point.allFinite() || !(std::abs(s.normal.norm() - 1) < 1e-6))
        std::abort();
    }
  } catch (const coneflow::Error&) {
  }
  return 0;
}
