// libFuzzer target: the Gmsh .msh 4.1 reader. Any input must give a mesh that validates or
// throw coneflow::Error.
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>

#include "coneflow/mesh/gmsh_reader.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  // The first byte picks the option that changes the reader's path (inverted tetrahedra).
  coneflow::GmshReadOptions options;
  if (size > 0) {
    options.reorient_inverted = (data[0] & 1) != 0;
    ++data;
    --size;
  }
  coneflow::GmshMesh mesh;
  try {
    std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
    mesh = coneflow::parse_gmsh(in, options, "fuzz.msh");
  } catch (const coneflow::Error&) {
    return 0;
  }
  mesh.mesh.validate();  // an accepted mesh must be valid: an Error here escapes
  return 0;
}
