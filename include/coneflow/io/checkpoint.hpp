// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Checkpoints of a body advanced by IncrementalSolver: everything a killed run needs to go on
/// from its last completed step and give the same results as an uninterrupted run.

#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <functional>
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
/// 2: sealed (byte-order marker and CRC-32 at the end, see seal()); 1 was unsealed.
constexpr std::uint32_t checkpoint_version = 2;

/// CRC-32 (IEEE 802.3, reflected polynomial 0xEDB88320, the checksum of zip and PNG) of
/// `n` bytes, continuing from `crc` (0 to start). It finds every error of up to 3 bits and
/// every burst of up to 32 bits anywhere in a file, which is what a flipped bit on a disk or in
/// a copy is; it is no protection against deliberate tampering.
inline std::uint32_t crc32(const void* data, std::size_t n, std::uint32_t crc = 0) {
  // Slicing by 8 (eight tables, eight bytes per step, ~5x the speed of the byte-wise loop:
  // a checkpoint of 100 MB is checked in well under a second). The bytes are combined one by
  // one, so the result does not depend on the host's byte order.
  using Tables = std::array<std::array<std::uint32_t, 256>, 8>;
  static const Tables t = [] {
    Tables tables{};
    for (std::uint32_t i = 0; i < 256; ++i) {
      std::uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1u) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      tables[0][i] = c;
    }
    for (std::size_t k = 1; k < 8; ++k)
      for (std::size_t i = 0; i < 256; ++i)
        tables[k][i] = (tables[k - 1][i] >> 8) ^ tables[0][tables[k - 1][i] & 0xFFu];
    return tables;
  }();
  const auto* p = static_cast<const unsigned char*>(data);
  crc = ~crc;
  for (; n >= 8; n -= 8, p += 8) {
    const std::uint32_t low = crc ^ (std::uint32_t{p[0]} | std::uint32_t{p[1]} << 8 |
                                     std::uint32_t{p[2]} << 16 | std::uint32_t{p[3]} << 24);
    crc = t[7][low & 0xFFu] ^ t[6][(low >> 8) & 0xFFu] ^ t[5][(low >> 16) & 0xFFu] ^
          t[4][low >> 24] ^ t[3][p[4]] ^ t[2][p[5]] ^ t[1][p[6]] ^ t[0][p[7]];
  }
  for (; n > 0; --n, ++p) crc = t[0][(crc ^ *p) & 0xFFu] ^ (crc >> 8);
  return ~crc;
}

/// The seal's trailer: 8 tag bytes, a 32-bit byte-order marker, the 64-bit payload length and
/// the CRC-32 of everything before the CRC (payload, tag, marker, length), 24 bytes in all.
constexpr char seal_tag[8] = {'c', 'f', 's', 'e', 'a', 'l', '0', '1'};
constexpr std::uint32_t seal_byte_order_marker = 0x01020304u;
constexpr std::size_t seal_trailer_size = 8 + 4 + 8 + 4;

inline std::uint32_t byte_swapped(std::uint32_t v) {
  return (v >> 24) | ((v >> 8) & 0xFF00u) | ((v << 8) & 0xFF0000u) | (v << 24);
}

/// Seals `payload` (any bytes: the caller's own magic, version and fields) for writing: appends
/// the 24-byte trailer described at seal_tag. unseal() gives back exactly `payload`, or throws
/// if a bit of the file changed. The trailer is in the host's byte order, like the payloads our
/// writers produce, and records that order so that a foreign file is named as such.
inline std::string seal(std::string payload) {
  const std::uint64_t length = payload.size();
  payload.append(seal_tag, sizeof seal_tag);
  payload.append(reinterpret_cast<const char*>(&seal_byte_order_marker), 4);
  payload.append(reinterpret_cast<const char*>(&length), 8);
  const std::uint32_t crc = crc32(payload.data(), payload.size());
  payload.append(reinterpret_cast<const char*>(&crc), 4);
  return payload;
}

/// True if `bytes` end with a seal trailer's tag (it may still fail unseal()'s checks). Lets a
/// reader tell a foreign, truncated or older unsealed file from a damaged sealed one.
inline bool is_sealed(const std::string& bytes) {
  return bytes.size() >= seal_trailer_size &&
         std::memcmp(bytes.data() + bytes.size() - seal_trailer_size, seal_tag, sizeof seal_tag) == 0;
}

/// Checks and removes the seal of the bytes read from `path` and returns the payload given to
/// seal(). Throws Error naming `path` (as "<what> '<path>'") if the file has no seal (truncated,
/// extended, another format), was written on a machine of the other byte order, or if any bit
/// of payload or trailer changed ("checksum mismatch"). Nothing of a refused file is returned.
inline std::string unseal(const std::string& path, std::string bytes,
                          const std::string& what = "file") {
  if (!is_sealed(bytes))
    throw Error(concat(what, " '", path, "' (", bytes.size(),
                       " bytes) has no seal at its end: it is truncated, has bytes appended, is "
                       "of another format, or was written by a coneflow too old to seal its files"));
  const char* trailer = bytes.data() + bytes.size() - seal_trailer_size;
  std::uint32_t marker = 0, stored_crc = 0;
  std::uint64_t length = 0;
  std::memcpy(&marker, trailer + 8, 4);
  std::memcpy(&length, trailer + 12, 8);
  std::memcpy(&stored_crc, trailer + 20, 4);
  const bool little = [] {
    const std::uint32_t one = 1;
    unsigned char first = 0;
    std::memcpy(&first, &one, 1);
    return first == 1;
  }();
  // Checked before the checksum: in a file of the other byte order the stored CRC is swapped
  // too, and "checksum mismatch" would wrongly call an intact file damaged.
  if (marker == byte_swapped(seal_byte_order_marker))
    throw Error(concat(what, " '", path, "' was written on a ", little ? "big" : "little",
                       "-endian machine and this one is ", little ? "little" : "big",
                       "-endian: the binary format is for restarts on the same kind of machine, "
                       "not portable between byte orders"));
  const std::uint32_t crc = crc32(bytes.data(), bytes.size() - 4);
  if (crc != stored_crc)
    throw Error(concat(what, " '", path, "': checksum mismatch (CRC-32 stored ", std::hex,
                       stored_crc, ", computed ", crc, std::dec,
                       "): the file is damaged (a changed bit, a partial copy); not loaded"));
  // The CRC covers the marker and the length, so with a matching CRC these hold for every file
  // seal() wrote; a file that passes the CRC but not these was made to fail.
  if (marker != seal_byte_order_marker || length != bytes.size() - seal_trailer_size)
    throw Error(concat(what, " '", path, "': the seal's byte-order marker or length is wrong (",
                       "length ", length, " for ", bytes.size() - seal_trailer_size,
                       " payload bytes); not loaded"));
  bytes.resize(bytes.size() - seal_trailer_size);
  return bytes;
}

/// Writes `path` atomically (write_file_atomically) with the bytes `write` puts on the stream,
/// sealed (seal()). Use with put_u64 / put_doubles / put_string for a checkpoint format of one's
/// own; read it back with read_sealed_file(). The payload is held in memory once.
inline void write_sealed_file(const std::string& path,
                              const std::function<void(std::ostream&)>& write) {
  std::ostringstream payload(std::ios::binary);
  write(payload);
  if (!payload) throw Error(concat("writing '", path, "': building its contents failed"));
  const std::string sealed = seal(payload.str());
  write_file_atomically(path, [&](std::ostream& out) {
    out.write(sealed.data(), static_cast<std::streamsize>(sealed.size()));
  });
}

/// Reads the whole file at `path` (Error "cannot open <what> '<path>'" if it cannot) and
/// returns its payload after unseal()'s checks; parse it with CheckpointReader(path, payload).
inline std::string read_sealed_file(const std::string& path, const std::string& what = "file") {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(concat("cannot open ", what, " '", path, "'"));
  std::stringstream buffer;
  buffer << in.rdbuf();
  return unseal(path, buffer.str(), what);
}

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
/// of machine, not an archive format), sealed with a byte-order marker and a CRC-32 of the whole
/// file (detail::seal), so that a damaged or foreign file is refused by read_checkpoint().
/// Throws Error if a value is not finite or on I/O failure.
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

  detail::write_sealed_file(path, [&](std::ostream& out) {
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
/// Error naming the file and the field on a missing, truncated, corrupted (any changed bit:
/// "checksum mismatch") or foreign file (another format or byte order) or a fingerprint/size
/// mismatch; `body` is changed only when the whole file has been validated. It first removes
/// the temporaries a killed writer of `path` left (remove_stale_temporaries).
template <class Order, class Yield, class Backend>
CheckpointInfo read_checkpoint(const std::string& path, const std::string& fingerprint,
                               IncrementalSolver<Order, Yield, Backend>& body) {
  // A resumed run is where the temporaries of the killed one are found.
  remove_stale_temporaries(path);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(detail::concat("cannot open checkpoint '", path, "'"));
  std::stringstream buffer;
  buffer << in.rdbuf();
  std::string bytes = buffer.str();
  // Named before unsealing, so that a foreign file is not reported as a damaged checkpoint.
  if (!detail::is_sealed(bytes) &&
      bytes.compare(0, sizeof detail::checkpoint_magic,
                    std::string(detail::checkpoint_magic, sizeof detail::checkpoint_magic)) != 0)
    throw Error(detail::concat("'", path, "' is not a coneflow checkpoint"));
  detail::CheckpointReader r(path, detail::unseal(path, std::move(bytes), "checkpoint"));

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
