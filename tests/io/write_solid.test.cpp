// VTU output of an IncrementalSolver's state (io/write_solid.hpp), read back from the ASCII file:
// the plastic fields, the yield utilisation and the element quality of a von Mises cube in
// homogeneous uniaxial compression, against the solver's arrays and the closed forms of
// elastic-perfectly plastic uniaxial compression; failing cases throw coneflow::Error.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <unistd.h>

#include "coneflow/fem/incremental_solver.hpp"
#include "coneflow/io/write_solid.hpp"
#include "coneflow/material/drucker_prager.hpp"
#include "coneflow/material/elastic.hpp"
#include "coneflow/material/newtonian.hpp"
#include "coneflow/material/von_mises.hpp"
#include "coneflow/mesh/box.hpp"
#include "support/compress_unit_cube.hpp"
#include "support/math_constants.hpp"

using namespace coneflow;
namespace fs = std::filesystem;

namespace {

using coneflow_test::kPi;

struct VtuArrays {
  Index points = 0, cells = 0;
  std::map<std::string, std::vector<double>> point, cell;
  std::map<std::string, int> point_components, cell_components;
};

// A small reader of write_vtu's ASCII output: the piece's counts and every DataArray of the
// PointData and CellData sections, by name (NumberOfComponents kept to check the sizes).
VtuArrays read_ascii_vtu(const fs::path& path) {
  std::ifstream in(path);
  std::stringstream buffer;
  buffer << in.rdbuf();
  const std::string text = buffer.str();
  auto attribute = [&](std::size_t from, std::size_t to, const std::string& key) {
    const std::size_t at = text.find(key + "=\"", from);
    REQUIRE(at < to);
    const std::size_t start = at + key.size() + 2;
    return text.substr(start, text.find('"', start) - start);
  };
  VtuArrays out;
  const std::size_t piece = text.find("<Piece");
  REQUIRE(piece != std::string::npos);
  const std::size_t piece_end = text.find('>', piece);
  out.points = std::stoi(attribute(piece, piece_end, "NumberOfPoints"));
  out.cells = std::stoi(attribute(piece, piece_end, "NumberOfCells"));
  auto section = [&](const std::string& tag, std::map<std::string, std::vector<double>>& arrays,
                     std::map<std::string, int>& comps) {
    const std::size_t begin = text.find("<" + tag);
    const std::size_t end = text.find("</" + tag + ">");
    REQUIRE(begin != std::string::npos);
    REQUIRE(end != std::string::npos);
    for (std::size_t at = text.find("<DataArray", begin); at < end;
         at = text.find("<DataArray", at + 1)) {
      const std::size_t open_end = text.find('>', at);
      REQUIRE(attribute(at, open_end, "format") == "ascii");
      const std::string name = attribute(at, open_end, "Name");
      const std::size_t nc = text.find("NumberOfComponents=\"", at);
      comps[name] = nc < open_end ? std::stoi(attribute(at, open_end, "NumberOfComponents")) : 1;
      const std::size_t close = text.find("</DataArray>", open_end);
      std::istringstream numbers(text.substr(open_end + 1, close - open_end - 1));
      std::vector<double> values;
      std::string token;
      // Read as text first so that "nan" or "inf" would show up as a non-finite value instead
      // of stopping the stream.
      while (numbers >> token) values.push_back(std::stod(token));
      arrays[name] = values;
    }
  };
  section("PointData", out.point, out.point_components);
  section("CellData", out.cell, out.cell_components);
  return out;
}

// Every array is finite and has one value per entity and component; VTK's tensor order is
// (xx, yy, zz, xy, yz, xz).
void check_valid(const VtuArrays& a) {
  for (const auto& [name, values] : a.point) {
    CHECK_MESSAGE(values.size() == static_cast<std::size_t>(a.points * a.point_components.at(name)), name);
    for (double x : values) REQUIRE_MESSAGE(std::isfinite(x), name);
  }
  for (const auto& [name, values] : a.cell) {
    CHECK_MESSAGE(values.size() == static_cast<std::size_t>(a.cells * a.cell_components.at(name)), name);
    for (double x : values) REQUIRE_MESSAGE(std::isfinite(x), name);
  }
}

fs::path scratch(const std::string& name) {
  return fs::temp_directory_path() /
         ("coneflow_write_solid_" + std::to_string(::getpid()) + "_" + name + ".vtu");
}

template <class Body>
VtuArrays write_and_read_body(const std::string& name, const Body& body) {
  const fs::path path = scratch(name);
  write_solid(path.string(), body, VtuEncoding::Ascii);
  VtuArrays a = read_ascii_vtu(path);
  fs::remove(path);
  return a;
}

constexpr double kE = 1e7, kNu = 0.3, kShear = 1e4;  // von Mises: sqrt(J2) <= k

// Unit cube of 6 P2P1 tetrahedra on rollers (u_x = 0 on x = 0, u_y = 0 on y = 0, u_z = 0 on
// z = 0), top face pushed down by `delta` per static step, sides free: homogeneous uniaxial
// compression, exact in the discretisation.
using VonMisesBody = IncrementalSolver<P2P1, VonMises>;
VonMisesBody uniaxial_cube() {
  VonMisesBody body(make_fe_space<P2P1>(box_mesh(Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones(), 1, 1, 1)),
            VonMises(kE, kNu, kShear));
  return body;
}

void compress(VonMisesBody& body, double delta) {
  const StepReport r = test::compress_unit_cube(body, delta);
  INFO(r.info.brief_report());
  REQUIRE(r.advanced);
}

// Smallest dihedral angle of the box_mesh Kuhn tetrahedra in a box of sides L: each tetrahedron
// is the path 0 -> L_i e_i -> + L_j e_j -> + L_k e_k over a permutation (i, j, k); its edges
// along e_i and e_k have the angles atan(L_k / L_j) and atan(L_i / L_j), the rest are larger
// near a cube (60 and 90 degrees). Over all six permutations: atan(min L / max L).
double kuhn_min_dihedral(const Eigen::Vector3d& sides) {
  return std::atan(sides.minCoeff() / sides.maxCoeff()) * 180 / kPi;
}

Eigen::Vector3d box_sides(const VonMisesBody& body) {
  const auto& x = body.space().mesh.vertices;
  return (x.colwise().maxCoeff() - x.colwise().minCoeff()).transpose();
}

}  // namespace

TEST_CASE("write_solid: plastic strain, equivalent plastic strain, utilisation, element quality") {
  const double sigma_y = std::sqrt(3.0) * kShear, eps_y = sigma_y / kE;  // uniaxial yield
  const double delta = 1e-3;
  VonMisesBody body = uniaxial_cube();

  // Before any step: zero plastic strain and utilisation, the cube's Kuhn tetrahedra at 45 deg.
  {
    const VtuArrays a = write_and_read_body("initial", body);
    check_valid(a);
    REQUIRE(a.cells == 6);
    for (const char* name : {"plastic strain [-]", "equivalent plastic strain [-]", "yield utilisation [-]"}) {
      REQUIRE_MESSAGE(a.point.count(name) == 1, name);
      REQUIRE_MESSAGE(a.cell.count(name) == 1, name);
      for (double x : a.cell.at(name)) CHECK(x == 0);
    }
    // dihedral_angles works in double with acos: 1e-12 degrees.
    for (double q : a.cell.at("min dihedral angle [deg]")) CHECK(q == doctest::Approx(45).epsilon(1e-12));
  }

  // Step 1, elastic: sigma_zz = -E delta, utilisation = E delta / sigma_y (= 0.577).
  compress(body, delta);
  {
    const VtuArrays a = write_and_read_body("elastic", body);
    check_valid(a);
    const double expected = kE * delta / sigma_y;
    // The step is solved to 1e-10 (gap and feasibility, relative): 1e-8 on the stress.
    for (double u : a.cell.at("yield utilisation [-]")) CHECK(u == doctest::Approx(expected).epsilon(1e-8));
    for (double u : a.point.at("yield utilisation [-]")) CHECK(u == doctest::Approx(expected).epsilon(1e-8));
    // No plastic flow: the cone's dual is zero up to the interior-point tolerance.
    for (double e : a.cell.at("equivalent plastic strain [-]")) CHECK(std::abs(e) < 1e-9);
  }

  // Steps 2..5: yield in step 2 (total strain 2e-3 > eps_y = 1.73e-3), then perfect plasticity.
  // Each step's strain increment is delta over the current height 1 - k delta (updated
  // geometry); the elastic part of the axial strain stays sigma_y / E, so the accumulated
  // plastic axial strain is p = sum_k delta / (1 - k delta) - eps_y and, the flow being the
  // deviatoric direction (-1, 1/2, 1/2), the equivalent plastic strain sqrt(2/3 e:e) is p too.
  double total = delta;
  for (int k = 1; k < 5; ++k) {
    total += delta / (1 - k * delta);
    compress(body, delta);
  }
  const double p = total - eps_y;
  REQUIRE(p > 1e-3);
  const VtuArrays a = write_and_read_body("plastic", body);
  check_valid(a);
  REQUIRE(a.points == body.space().num_nodes());
  const auto& util = a.cell.at("yield utilisation [-]");
  const auto& eq = a.cell.at("equivalent plastic strain [-]");
  const auto& ep = a.cell.at("plastic strain [-]");
  const auto& quality = a.cell.at("min dihedral angle [deg]");
  const double expected_quality = kuhn_min_dihedral(box_sides(body));
  MESSAGE("plastic axial strain p = " << p << ", VTU cell 0: equivalent " << eq[0]
                                      << ", utilisation " << util[0] << ", min dihedral "
                                      << quality[0] << " (closed form " << expected_quality
                                      << "); relative errors: equivalent " << (eq[0] - p) / p
                                      << ", utilisation " << util[0] - 1);
  for (Index e = 0; e < 6; ++e) {
    const auto ue = static_cast<std::size_t>(e);
    // Against the solver's arrays: ASCII carries 17 digits, so exact to the last rounding.
    double eq_mean = 0, u_max = 0;
    Eigen::Matrix<double, 6, 1> ep_mean = Eigen::Matrix<double, 6, 1>::Zero();
    for (int v = 0; v < 4; ++v) {
      eq_mean += body.equivalent_plastic_strain()[ue][v] / 4;
      ep_mean += body.plastic_strain()[ue].segment<6>(6 * v) / 4;
      u_max = std::max(u_max, body.material().utilisation(body.state().stress[ue].segment<6>(6 * v)));
    }
    CHECK(eq[ue] == doctest::Approx(eq_mean).epsilon(1e-14));
    CHECK(util[ue] == doctest::Approx(u_max).epsilon(1e-14));
    // VTK order (xx, yy, zz, xy, yz, xz), tensor shears (the solver's are engineering).
    CHECK(ep[6 * ue + 2] == doctest::Approx(ep_mean[2]).epsilon(1e-14));
    CHECK(ep[6 * ue + 3] == doctest::Approx(0.5 * ep_mean[3]).scale(1e-6 * p));
    // Against the closed form. The step is solved to 1e-10 (gap, feasibility), the duals, i.e.
    // the plastic strains, to ~1e-7 of p, the stress sits on the cone to ~1e-9.
    CHECK(util[ue] == doctest::Approx(1).epsilon(1e-7));
    CHECK(eq[ue] == doctest::Approx(p).epsilon(1e-6));
    CHECK(ep[6 * ue + 2] == doctest::Approx(-p).epsilon(1e-6));
    CHECK(ep[6 * ue + 0] == doctest::Approx(p / 2).epsilon(1e-6));
    CHECK(ep[6 * ue + 1] == doctest::Approx(p / 2).epsilon(1e-6));
    // No plastic shear: zero to the same 1e-6 of p (measured: <= 2.2e-7 p).
    for (int c = 3; c < 6; ++c) CHECK(std::abs(ep[6 * ue + c]) < 1e-6 * p);
    CHECK(quality[ue] >= expected_quality - 1e-9);
  }
  // The flattest tetrahedra reach the closed-form angle of the deformed box exactly.
  CHECK(*std::min_element(quality.begin(), quality.end()) ==
        doctest::Approx(expected_quality).epsilon(1e-9));
  CHECK(expected_quality < 45 - 0.1);  // the box did change shape
  // Point data of a homogeneous state: the same values at every node.
  for (double x : a.point.at("equivalent plastic strain [-]")) CHECK(x == doctest::Approx(p).epsilon(1e-6));
  for (double x : a.point.at("yield utilisation [-]")) CHECK(x == doctest::Approx(1).epsilon(1e-7));
}

TEST_CASE("write_solid: no utilisation without a strength; mismatched or non-finite state throws") {
  CHECK_FALSE(yield_cone_has_strength_v<Elastic>);
  CHECK_FALSE(yield_cone_has_strength_v<Newtonian>);
  CHECK(yield_cone_has_strength_v<VonMises>);
  // Cohesionless sand has strength under compression.
  CHECK(yield_cone_has_strength_v<DruckerPrager<>>);

  IncrementalSolver<P1P0, Elastic> elastic(
      make_fe_space<P1P0>(box_mesh(Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones(), 1, 1, 1)),
      Elastic(kE, kNu));
  const VtuArrays a = write_and_read_body("elastic_model", elastic);
  check_valid(a);
  CHECK(a.point.count("yield utilisation [-]") == 0);
  CHECK(a.cell.count("yield utilisation [-]") == 0);
  CHECK(a.cell.count("equivalent plastic strain [-]") == 1);
  CHECK(a.points == 8);  // P1: linear tetrahedra on the vertices

  const fs::path path = scratch("broken");
  using doctest::Contains;
  {
    VonMisesBody body = uniaxial_cube();
    body.state().stress.pop_back();
    CHECK_THROWS_WITH_AS(write_solid(path.string(), body), Contains("stress elements = 5"), Error);
  }
  {
    VonMisesBody body = uniaxial_cube();
    body.state().velocity.resize(7);
    CHECK_THROWS_WITH_AS(write_solid(path.string(), body), Contains("velocity size = 7"), Error);
  }
  {
    VonMisesBody body = uniaxial_cube();
    body.restore_history(body.displacement(), {}, {});
    body.state().stress[2][4] = std::nan("");
    CHECK_THROWS_AS(write_solid(path.string(), body), Error);
  }
  CHECK_FALSE(fs::exists(path));  // never a half-written file
}
