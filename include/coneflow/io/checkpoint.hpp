#pragma once
/// @file
/// Checkpoints of a body advanced by IncrementalSolver: everything a killed run needs to go on
/// from its last completed step and give the same results as an uninterrupted run.

#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "coneflow/core/error.hpp"
#include "coneflow/fem/incremental_solver.hpp"
#include "coneflow/io/atomic_file.hpp"

namespace coneflow {

/// What a checkpoint records besides the body: where the run was and what it was.
struct CheckpointInfo {
  /// Identifies the run's set-up (e.g. its command-line arguments). A checkpoint is only read
  /// back into a run with the same fingerprint: resuming a different problem is refused.
  std::string fingerprint;
  std::int64_t step = 0;  ///< number of completed steps
  double time = 0;        ///< simulated time (or load factor) after them [s]
  /// The run's own record (e.g. its per-step history, so summaries can be rewritten in full
  /// after a restart); stored and returned verbatim.
  std::string payload;
};

namespace detail {

constexpr char checkpoint_magic[] = "coneflow-checkpoint";
constexpr std::uint32_t checkpoint_version = 1;

inline void put_u64(std::ostream& out, std::uint64_t v) {
  out.write(reinterpret_cast<const char*>(&v), sizeof v);
}
inline void put_doubles(std::ostream& out, const double* p, std::size_t n) {
  put_u64(out, n);
  out.write(reinterpret_cast<const char*>(p), static_cast<std::streamsize>(n * sizeof(double)));
}
inline void put_string(std::ostream& out, const std::string& s) {
  put_u64(out, s.size());
  out.write(s.data(), static_cast<std::streamsize>(s.size()));
}

/// Reads a checkpoint's bytes with bounds checks; every failure names the file and the field.
class CheckpointReader {
 public:
  CheckpointReader(std::string path, std::string bytes)
      : path_(std::move(path)), bytes_(std::move(bytes)) {}

  void take(void* dst, std::size_t n, const char* field) {
    if (n > bytes_.size() - pos_)
      throw Error(concat("checkpoint '", path_, "': truncated in field '", field, "' (needs ", n,
                         " bytes at offset ", pos_, ", file has ", bytes_.size(), ")"));
    std::memcpy(dst, bytes_.data() + pos_, n);
    pos_ += n;
  }
  std::uint64_t u64(const char* field) {
    std::uint64_t v = 0;
    take(&v, sizeof v, field);
    return v;
  }
  std::string string(const char* field) {
    const std::uint64_t n = u64(field);
    if (n > bytes_.size() - pos_)
      throw Error(concat("checkpoint '", path_, "': field '", field, "' claims ", n,
                         " bytes, only ", bytes_.size() - pos_, " remain"));
    std::string s(bytes_.data() + pos_, static_cast<std::size_t>(n));
    pos_ += static_cast<std::size_t>(n);
    return s;
  }
  /// Reads a double array that must hold exactly `expected` finite values.
  void doubles(double* dst, std::size_t expected, const char* field) {
    const std::uint64_t n = u64(field);
    if (n != expected)
      throw Error(concat("checkpoint '", path_, "': field '", field, "' has ", n,
                         " values, this run needs ", expected,
                         " (a different mesh or element order?)"));
    take(dst, expected * sizeof(double), field);
    for (std::size_t i = 0; i < expected; ++i)
      if (!std::isfinite(dst[i]))
        throw Error(concat("checkpoint '", path_, "': field '", field, "' value ", i,
                           " is not finite"));
  }
  void finish() const {
    if (pos_ != bytes_.size())
      throw Error(concat("checkpoint '", path_, "': ", bytes_.size() - pos_,
                         " unexpected trailing bytes"));
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_, bytes_;
  std::size_t pos_ = 0;
};

}  // namespace detail

/// Writes a checkpoint of `body` (geometry, stress, velocity, total displacement, plastic
/// strains) and `info` to `path`, atomically: a run killed while writing leaves the previous
/// checkpoint intact. The format is binary in the host's byte order (a restart on the same kind
/// of machine, not an archive format). Throws Error if a value is not finite or on I/O failure.
template <class Order, class Yield, class Backend>
void write_checkpoint(const std::string& path, const IncrementalSolver<Order, Yield, Backend>& body,
                      const CheckpointInfo& info) {
  const auto& space = body.space();
  const auto& state = body.state();
  constexpr int SD = Order::stress_dofs, SN = Order::stress_nodes;
  const std::size_t ne = static_cast<std::size_t>(space.num_elements());
  if (!std::isfinite(info.time)) detail::throw_invalid("CheckpointInfo.time", info.time, "finite");
  if (info.step < 0) detail::throw_invalid("CheckpointInfo.step", info.step, ">= 0");

  // Gather into flat arrays first so that a non-finite value is found before anything is written.
  const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> nodes = space.nodes;
  std::vector<double> stress(ne * SD), plastic, equivalent;
  for (std::size_t e = 0; e < ne; ++e)
    Eigen::Map<Eigen::Matrix<double, SD, 1>>(stress.data() + e * SD) = state.stress[e];
  const auto& ep = body.plastic_strain();
  const auto& eq = body.equivalent_plastic_strain();
  if (!ep.empty()) {
    plastic.resize(ne * SD);
    equivalent.resize(ne * SN);
    for (std::size_t e = 0; e < ne; ++e) {
      Eigen::Map<Eigen::Matrix<double, SD, 1>>(plastic.data() + e * SD) = ep[e];
      Eigen::Map<Eigen::Matrix<double, SN, 1>>(equivalent.data() + e * SN) = eq[e];
    }
  }
  auto finite = [](const double* p, std::size_t n) {
    for (std::size_t i = 0; i < n; ++i)
      if (!std::isfinite(p[i])) return false;
    return true;
  };
  const Vector velocity = state.velocity.size() ? state.velocity : Vector::Zero(space.num_dofs());
  if (!finite(nodes.data(), static_cast<std::size_t>(nodes.size())) ||
      !finite(stress.data(), stress.size()) || !velocity.allFinite() ||
      !body.displacement().allFinite() || !finite(plastic.data(), plastic.size()) ||
      !finite(equivalent.data(), equivalent.size()))
    throw Error(detail::concat("write_checkpoint '", path,
                               "': the state has non-finite values; not written (the previous "
                               "checkpoint is kept)"));

  write_file_atomically(path, [&](std::ostream& out) {
    out.write(detail::checkpoint_magic, sizeof detail::checkpoint_magic);
    detail::put_u64(out, detail::checkpoint_version);
    detail::put_string(out, info.fingerprint);
    detail::put_u64(out, static_cast<std::uint64_t>(info.step));
    out.write(reinterpret_cast<const char*>(&info.time), sizeof info.time);
    detail::put_string(out, info.payload);
    detail::put_u64(out, static_cast<std::uint64_t>(Order::displacement_nodes));
    detail::put_u64(out, static_cast<std::uint64_t>(SD));
    detail::put_doubles(out, nodes.data(), static_cast<std::size_t>(nodes.size()));
    detail::put_doubles(out, stress.data(), stress.size());
    detail::put_doubles(out, velocity.data(), static_cast<std::size_t>(velocity.size()));
    detail::put_doubles(out, body.displacement().data(),
                        static_cast<std::size_t>(body.displacement().size()));
    detail::put_u64(out, ep.empty() ? 0 : 1);
    if (!ep.empty()) {
      detail::put_doubles(out, plastic.data(), plastic.size());
      detail::put_doubles(out, equivalent.data(), equivalent.size());
    }
  });
}

/// Reads the checkpoint at `path` into `body`, which must have been set up exactly as the run
/// that wrote it (same mesh, element order, material, boundary conditions and loads: those are
/// not stored) and whose fingerprint is `fingerprint`. Returns the stored CheckpointInfo. Throws
/// Error naming the file and the field on a missing, truncated, corrupted or foreign file or a
/// fingerprint/size mismatch; `body` is changed only when the whole file has been validated.
template <class Order, class Yield, class Backend>
CheckpointInfo read_checkpoint(const std::string& path, const std::string& fingerprint,
                               IncrementalSolver<Order, Yield, Backend>& body) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(detail::concat("cannot open checkpoint '", path, "'"));
  std::stringstream buffer;
  buffer << in.rdbuf();
  detail::CheckpointReader r(path, buffer.str());

  char magic[sizeof detail::checkpoint_magic] = {};
  r.take(magic, sizeof magic, "magic");
  if (std::memcmp(magic, detail::checkpoint_magic, sizeof magic) != 0)
    throw Error(detail::concat("'", path, "' is not a coneflow checkpoint"));
  const std::uint64_t version = r.u64("version");
  if (version != detail::checkpoint_version)
    throw Error(detail::concat("checkpoint '", path, "': version ", version,
                               ", this build reads version ", detail::checkpoint_version));
  CheckpointInfo info;
  info.fingerprint = r.string("fingerprint");
  if (info.fingerprint != fingerprint)
    throw Error(detail::concat("checkpoint '", path, "' was written by a different run set-up:\n  ",
                               info.fingerprint, "\nthis run is:\n  ", fingerprint));
  info.step = static_cast<std::int64_t>(r.u64("step"));
  r.take(&info.time, sizeof info.time, "time");
  if (!std::isfinite(info.time) || info.step < 0)
    throw Error(detail::concat("checkpoint '", path, "': step ", info.step, " time ", info.time,
                               " (need step >= 0, finite time)"));
  info.payload = r.string("payload");

  constexpr int SD = Order::stress_dofs, SN = Order::stress_nodes;
  auto& space = body.space();
  const std::size_t ne = static_cast<std::size_t>(space.num_elements());
  const std::size_t nd = static_cast<std::size_t>(space.num_dofs());
  if (r.u64("displacement nodes per element") != static_cast<std::uint64_t>(Order::displacement_nodes) ||
      r.u64("stress dofs per element") != static_cast<std::uint64_t>(SD))
    throw Error(detail::concat("checkpoint '", path, "': written for another element order"));
  Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> nodes(space.num_nodes(), 3);
  r.doubles(nodes.data(), static_cast<std::size_t>(nodes.size()), "nodes");
  std::vector<double> stress(ne * SD);
  r.doubles(stress.data(), stress.size(), "stress");
  Vector velocity(static_cast<Index>(nd)), displacement(static_cast<Index>(nd));
  r.doubles(velocity.data(), nd, "velocity");
  r.doubles(displacement.data(), nd, "displacement");
  std::vector<Eigen::Matrix<double, SD, 1>> plastic;
  std::vector<Eigen::Matrix<double, SN, 1>> equivalent;
  const std::uint64_t has_plastic = r.u64("plastic flag");
  if (has_plastic > 1)
    throw Error(detail::concat("checkpoint '", path, "': plastic flag ", has_plastic, " (0 or 1)"));
  if (has_plastic) {
    std::vector<double> p(ne * SD), q(ne * SN);
    r.doubles(p.data(), p.size(), "plastic strain");
    r.doubles(q.data(), q.size(), "equivalent plastic strain");
    plastic.resize(ne);
    equivalent.resize(ne);
    for (std::size_t e = 0; e < ne; ++e) {
      plastic[e] = Eigen::Map<const Eigen::Matrix<double, SD, 1>>(p.data() + e * SD);
      equivalent[e] = Eigen::Map<const Eigen::Matrix<double, SN, 1>>(q.data() + e * SN);
    }
  }
  r.finish();

  // Everything validated: apply.
  body.restore_history(std::move(displacement), std::move(plastic), std::move(equivalent));
  space.nodes = nodes;
  space.mesh.vertices = space.nodes.topRows(space.num_vertices());
  auto& state = body.state();
  for (std::size_t e = 0; e < ne; ++e)
    state.stress[e] = Eigen::Map<const Eigen::Matrix<double, SD, 1>>(stress.data() + e * SD);
  state.velocity = std::move(velocity);
  return info;
}

}  // namespace coneflow
