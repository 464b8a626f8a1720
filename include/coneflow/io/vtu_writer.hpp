// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// VTK XML UnstructuredGrid (.vtu) output of a tetrahedral mesh with point and cell data.

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <ostream>
#include <string>
#include <type_traits>
#include <vector>

#include "coneflow/core/error.hpp"
#include "coneflow/io/atomic_file.hpp"
#include "coneflow/mesh/p2_numbering.hpp"
#include "coneflow/mesh/tetra_mesh.hpp"

namespace coneflow {

/// What a VtuField holds per point or cell.
enum class VtuFieldKind {
  Scalars,           ///< 1 component
  Vectors,           ///< 3 components (x, y, z)
  SymmetricTensors,  ///< 6 components, given in coneflow's Voigt order (xx, yy, zz, xy, xz, yz),
                    ///< written in VTK's order (xx, yy, zz, xy, yz, xz)
};

/// Number of components of a field kind.
inline int components(VtuFieldKind kind) {
  return kind == VtuFieldKind::Scalars ? 1 : kind == VtuFieldKind::Vectors ? 3 : 6;
}

/// A named point or cell field; values are entity-major: entity i, component c at
/// values[i * components + c]. Units are the caller's (name them in `name`, e.g. "stress [Pa]").
struct VtuField {
  std::string name;  ///< as ParaView shows it (units in brackets)
  VtuFieldKind kind = VtuFieldKind::Scalars;  ///< scalars, vectors or symmetric tensors
  std::vector<double> values;  ///< entity-major, see above
};

/// How the arrays are stored: readable ASCII (17 significant digits, exact round trip) or
/// base64-encoded binary in an `<AppendedData>` block (compact; still well-formed XML).
enum class VtuEncoding { Ascii, Base64Appended };

/// Options of write_vtu().
struct VtuOptions {
  /// false: VTK_TETRA (10) cells on the mesh vertices; true: VTK_QUADRATIC_TETRA (24) cells on
  /// the P2 nodes (vertices, then edge midpoints in p2_numbering() order), so point data must
  /// have p2_numbering(mesh).num_nodes() entries.
  bool quadratic = false;
  VtuEncoding encoding = VtuEncoding::Base64Appended;  ///< how the arrays are stored
};

namespace detail {

inline std::string xml_escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&apos;"; break;
      default: out += c;
    }
  }
  return out;
}

inline std::string base64(const unsigned char* data, std::size_t n) {
  static const char* table = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve(4 * ((n + 2) / 3));
  for (std::size_t i = 0; i < n; i += 3) {
    const std::uint32_t a = data[i];
    const std::uint32_t b = i + 1 < n ? data[i + 1] : 0;
    const std::uint32_t c = i + 2 < n ? data[i + 2] : 0;
    const std::uint32_t v = (a << 16) | (b << 8) | c;
    out += table[(v >> 18) & 63];
    out += table[(v >> 12) & 63];
    out += i + 1 < n ? table[(v >> 6) & 63] : '=';
    out += i + 2 < n ? table[v & 63] : '=';
  }
  return out;
}

/// Collects the DataArrays of one file, either inline ASCII or appended base64 blocks.
class VtuArrays {
 public:
  explicit VtuArrays(VtuEncoding e) : encoding_(e) {}

  template <class T>
  void write(std::ostream& out, const char* type, const std::string& name, int comps,
             const std::vector<T>& data, const char* indent) {
    out << indent << "<DataArray type=\"" << type << "\" Name=\"" << xml_escape(name) << "\"";
    if (comps > 1) out << " NumberOfComponents=\"" << comps << "\"";
    if (encoding_ == VtuEncoding::Ascii) {
      out << " format=\"ascii\">\n";
      for (std::size_t i = 0; i < data.size(); ++i) {
        if (i % 12 == 0)
          out << (i ? "\n" : "") << indent << "  ";
        else
          out << ' ';
        if constexpr (std::is_same_v<T, std::uint8_t>)
          out << static_cast<int>(data[i]);
        else
          out << data[i];
      }
      out << "\n" << indent << "</DataArray>\n";
    } else {
      out << " format=\"appended\" offset=\"" << appended_.size() << "\"/>\n";
      // One block = UInt64 byte count followed by the data, base64-encoded together.
      const std::uint64_t bytes = data.size() * sizeof(T);
      std::vector<unsigned char> raw(sizeof(bytes) + bytes);
      std::memcpy(raw.data(), &bytes, sizeof(bytes));
      if (bytes) std::memcpy(raw.data() + sizeof(bytes), data.data(), bytes);
      appended_ += base64(raw.data(), raw.size());
    }
  }

  void finish(std::ostream& out) const {
    if (encoding_ == VtuEncoding::Base64Appended)
      out << "  <AppendedData encoding=\"base64\">\n   _" << appended_ << "\n  </AppendedData>\n";
  }

 private:
  VtuEncoding encoding_;
  std::string appended_;
};

inline bool little_endian() {
  const std::uint16_t one = 1;
  unsigned char b;
  std::memcpy(&b, &one, 1);
  return b == 1;
}

}  // namespace detail

/// Writes the mesh with its point and cell data to `path` (.vtu), atomically (temporary file,
/// then rename). Throws Error if a field has the wrong number of values for its kind and entity
/// count, a value is not finite, two fields share a name, or the mesh is invalid.
inline void write_vtu(const std::string& path, const TetraMesh& mesh,
                      const std::vector<VtuField>& point_data,
                      const std::vector<VtuField>& cell_data, const VtuOptions& options = {}) {
  mesh.validate();
  const Index cells = mesh.num_tetrahedra();
  P2Numbering p2;
  Eigen::Matrix<Scalar, Eigen::Dynamic, 3> points;
  if (options.quadratic) {
    p2 = p2_numbering(mesh);
    points = p2_node_coordinates(mesh, p2);
  } else {
    points = mesh.vertices;
  }
  const Index npoints = static_cast<Index>(points.rows());
  auto check = [&](const std::vector<VtuField>& fields, Index count, const char* where) {
    for (std::size_t f = 0; f < fields.size(); ++f) {
      const VtuField& field = fields[f];
      const std::size_t want = static_cast<std::size_t>(count) * static_cast<std::size_t>(components(field.kind));
      if (field.values.size() != want)
        throw Error(detail::concat("VTU ", where, " field '", field.name, "' has ",
                                   field.values.size(), " values: it must have ", want, " (",
                                   count, " entities x ", components(field.kind), " components)"));
      for (std::size_t i = 0; i < want; ++i)
        if (!std::isfinite(field.values[i]))
          throw Error(detail::concat("VTU ", where, " field '", field.name, "' value ", i, " = ",
                                     field.values[i], ": values must be finite"));
      for (std::size_t g = 0; g < f; ++g)
        if (fields[g].name == field.name)
          throw Error(detail::concat("VTU ", where, " field name '", field.name, "' is used twice"));
    }
  };
  check(point_data, npoints, "point");
  check(cell_data, cells, "cell");

  // Map of coneflow's P2 node order to VTK's quadratic tetra order: VTK edges (0,1), (1,2),
  // (0,2), (0,3), (1,3), (2,3) are our nodes 4, 7, 5, 6, 8, 9.
  static constexpr int vtk_from_ours[10] = {0, 1, 2, 3, 4, 7, 5, 6, 8, 9};
  const int per_cell = options.quadratic ? 10 : 4;
  std::vector<std::int64_t> connectivity, offsets;
  connectivity.reserve(static_cast<std::size_t>(cells) * per_cell);
  offsets.reserve(static_cast<std::size_t>(cells));
  for (Index t = 0; t < cells; ++t) {
    for (int k = 0; k < per_cell; ++k)
      connectivity.push_back(options.quadratic
                                 ? p2.element_nodes[static_cast<std::size_t>(t)][vtk_from_ours[k]]
                                 : mesh.tetrahedra[static_cast<std::size_t>(t)][k]);
    offsets.push_back(static_cast<std::int64_t>(connectivity.size()));
  }
  const std::vector<std::uint8_t> types(static_cast<std::size_t>(cells),
                                        options.quadratic ? 24 : 10);
  std::vector<double> xyz(static_cast<std::size_t>(npoints) * 3);
  for (Index i = 0; i < npoints; ++i)
    for (int d = 0; d < 3; ++d) xyz[static_cast<std::size_t>(3 * i + d)] = points(i, d);
  auto vtk_values = [](const VtuField& f) {
    if (f.kind != VtuFieldKind::SymmetricTensors) return f.values;
    std::vector<double> v(f.values.size());
    for (std::size_t i = 0; i < v.size(); i += 6) {
      // ours (xx, yy, zz, xy, xz, yz) -> VTK (xx, yy, zz, xy, yz, xz)
      v[i] = f.values[i];
      v[i + 1] = f.values[i + 1];
      v[i + 2] = f.values[i + 2];
      v[i + 3] = f.values[i + 3];
      v[i + 4] = f.values[i + 5];
      v[i + 5] = f.values[i + 4];
    }
    return v;
  };

  write_file_atomically(path, [&](std::ostream& out) {
    out.precision(std::numeric_limits<double>::max_digits10);
    detail::VtuArrays arrays(options.encoding);
    out << "<?xml version=\"1.0\"?>\n"
        << "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\""
        << (detail::little_endian() ? "LittleEndian" : "BigEndian")
        << "\" header_type=\"UInt64\">\n"
        << "  <UnstructuredGrid>\n"
        << "    <Piece NumberOfPoints=\"" << npoints << "\" NumberOfCells=\"" << cells << "\">\n";
    auto fields = [&](const char* tag, const std::vector<VtuField>& list) {
      out << "      <" << tag << ">\n";
      for (const VtuField& f : list)
        arrays.write(out, "Float64", f.name, components(f.kind), vtk_values(f), "        ");
      out << "      </" << tag << ">\n";
    };
    fields("PointData", point_data);
    fields("CellData", cell_data);
    out << "      <Points>\n";
    arrays.write(out, "Float64", "Points", 3, xyz, "        ");
    out << "      </Points>\n      <Cells>\n";
    arrays.write(out, "Int64", "connectivity", 1, connectivity, "        ");
    arrays.write(out, "Int64", "offsets", 1, offsets, "        ");
    arrays.write(out, "UInt8", "types", 1, types, "        ");
    out << "      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n";
    arrays.finish(out);
    out << "</VTKFile>\n";
  });
}

}  // namespace coneflow
