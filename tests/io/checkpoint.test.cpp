// Checkpoints: a run stopped after a checkpoint and resumed from it gives the same result as the
// run that was never stopped; damaged or foreign checkpoints are refused with a message naming
// the file and the field, and leave the body untouched.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <string>

#include <unistd.h>

#include "coneflow/io/checkpoint.hpp"
#include "coneflow/material/drucker_prager.hpp"
#include "coneflow/mesh/box.hpp"
#include "support/math_constants.hpp"

using namespace coneflow;

namespace {

using coneflow_test::kPi;
using Model = DruckerPrager<DruckerPragerFit::Extension>;
using Body = IncrementalSolver<P2P1, Model>;

// A 1 m cube of soil standing on a fixed base with its x = 0 face held, released with a
// geostatic stress (K0 = 0.5) that its free faces cannot carry: it yields in the first steps,
// so velocity, stress, geometry and plastic strains all change from step to step.
Body make_block(int cells = 2) {
  Body body(make_fe_space<P2P1>(box_mesh(Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones(), cells, 1, cells)),
            Model(1e6, 0.3, 2e3, 30 * kPi / 180), 1800);
  add_clamp(body.dirichlet(), body.space(), 2, 0.0);
  add_clamp(body.dirichlet(), body.space(), 0, 0.0);
  body.set_body_force(Eigen::Vector3d(0, 0, -1800 * 9.81));
  for (Index e = 0; e < body.space().num_elements(); ++e) {
    const auto x = body.space().element_vertices(e);
    auto& s = body.state().stress[static_cast<std::size_t>(e)];
    s.setZero();
    for (int v = 0; v < P2P1::stress_nodes; ++v) {
      s[6 * v + 2] = -1800 * 9.81 * (1 - x(v, 2));
      s[6 * v + 0] = s[6 * v + 1] = 0.5 * s[6 * v + 2];
    }
  }
  return body;
}

StepSettings dynamic_step() {
  StepSettings s;
  s.dt = 0.02;
  s.theta1 = s.theta2 = 1;
  return s;
}

void advance(Body& body, int steps) {
  for (int k = 0; k < steps; ++k) {
    const StepReport r = body.step(dynamic_step());
    INFO(r.info.brief_report());
    REQUIRE(r.advanced);
  }
}

double relative_difference(const Vector& a, const Vector& b) {
  return (a - b).norm() / std::max(1e-300, b.norm());
}

Vector flat_stress(const Body& body) {
  Vector s(body.space().num_elements() * P2P1::stress_dofs);
  for (Index e = 0; e < body.space().num_elements(); ++e)
    s.segment<P2P1::stress_dofs>(e * P2P1::stress_dofs) = body.state().stress[static_cast<std::size_t>(e)];
  return s;
}

Vector flat_plastic(const Body& body) {
  Vector s(body.space().num_elements() * P2P1::stress_nodes);
  for (Index e = 0; e < body.space().num_elements(); ++e)
    s.segment<P2P1::stress_nodes>(e * P2P1::stress_nodes) =
        body.equivalent_plastic_strain()[static_cast<std::size_t>(e)];
  return s;
}

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void write_bytes(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
}

}  // namespace

TEST_CASE("checkpoint: a resumed run reproduces the uninterrupted one") {
  const std::string path = "coneflow_test_checkpoint.bin";
  Body uninterrupted = make_block();
  advance(uninterrupted, 2);
  write_checkpoint(path, uninterrupted, CheckpointInfo{"block K0=0.5", 2, 0.04, "history\n"});
  const Vector stress_at_checkpoint = flat_stress(uninterrupted);
  advance(uninterrupted, 2);
  // The block really is yielding and moving, so the comparison below is not between zeros.
  REQUIRE(flat_plastic(uninterrupted).maxCoeff() > 1e-4);
  REQUIRE(uninterrupted.state().velocity.norm() > 1e-3);

  Body resumed = make_block();
  const CheckpointInfo info = read_checkpoint(path, "block K0=0.5", resumed);
  CHECK(info.step == 2);
  CHECK(info.time == 0.04);
  CHECK(info.payload == "history\n");
  // Restored bit for bit.
  CHECK((flat_stress(resumed) - stress_at_checkpoint).cwiseAbs().maxCoeff() == 0);
  advance(resumed, 2);
  // Same arithmetic on the same data; only the order of the parallel scatter into S may differ
  // (round-off, amplified by the interior-point iterations to well below 1e-8).
  CHECK(relative_difference(resumed.displacement(), uninterrupted.displacement()) < 1e-8);
  CHECK(relative_difference(resumed.state().velocity, uninterrupted.state().velocity) < 1e-8);
  CHECK(relative_difference(flat_stress(resumed), flat_stress(uninterrupted)) < 1e-8);
  CHECK(relative_difference(flat_plastic(resumed), flat_plastic(uninterrupted)) < 1e-8);
  CHECK((resumed.space().nodes - uninterrupted.space().nodes).cwiseAbs().maxCoeff() < 1e-10);
  std::remove(path.c_str());
}

TEST_CASE("checkpoint: damaged or foreign files are refused and leave the body untouched") {
  const std::string path = "coneflow_test_checkpoint_bad.bin";
  Body written = make_block();
  advance(written, 1);
  write_checkpoint(path, written, CheckpointInfo{"run A", 1, 0.02, ""});
  const std::string good = read_bytes(path);

  Body target = make_block();
  const Vector before = flat_stress(target);
  auto refused = [&](const std::string& fingerprint, const std::string& needle) {
    std::string message;
    try {
      read_checkpoint(path, fingerprint, target);
    } catch (const Error& e) {
      message = e.what();
    }
    INFO(message);
    CHECK(message.find(needle) != std::string::npos);
    CHECK(message.find(path) != std::string::npos);
    CHECK(flat_stress(target) == before);
  };

  refused("run B", "different run set-up");
  write_bytes(path, good.substr(0, good.size() - 17));
  refused("run A", "truncated");
  write_bytes(path, good + "x");
  refused("run A", "no seal");
  write_bytes(path, "not a checkpoint at all, just text that is long enough");
  refused("run A", "not a coneflow checkpoint");
  // A NaN planted in the stored stress array (the last 8 bytes before the velocity are stress),
  // in a file sealed again so that it passes the checksum: the reader's own checks still hold.
  {
    std::string bad = detail::unseal(path, good);
    const double nan = std::numeric_limits<double>::quiet_NaN();
    const std::size_t velocity_values = static_cast<std::size_t>(written.space().num_dofs());
    // Layout from the end: plastic flag + 2 arrays (each: count + values), displacement,
    // velocity (each: count + values); the stress array's last value precedes velocity's count.
    const std::size_t ne = static_cast<std::size_t>(written.space().num_elements());
    const std::size_t tail = 8 + (8 + ne * P2P1::stress_dofs * 8) + (8 + ne * P2P1::stress_nodes * 8) +
                             2 * (8 + velocity_values * 8);
    std::memcpy(&bad[bad.size() - tail - 8], &nan, 8);
    write_bytes(path, detail::seal(bad));
    refused("run A", "not finite");
  }
  // A checkpoint of another mesh.
  {
    Body other(make_fe_space<P2P1>(box_mesh(Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones(), 1, 1, 1)),
               Model(1e6, 0.3, 2e3, 30 * kPi / 180), 1800);
    write_checkpoint(path, other, CheckpointInfo{"run A", 0, 0, ""});
    refused("run A", "'nodes'");
  }
  std::remove(path.c_str());
  std::string missing;
  try {
    read_checkpoint(path, "run A", target);
  } catch (const Error& e) {
    missing = e.what();
  }
  CHECK(missing.find("cannot open checkpoint") != std::string::npos);
}

TEST_CASE("checkpoint: a non-finite state is not written and the previous checkpoint survives") {
  const std::string path = "coneflow_test_checkpoint_nan.bin";
  Body body = make_block();
  write_checkpoint(path, body, CheckpointInfo{"run", 0, 0, ""});
  const std::string before = read_bytes(path);
  body.state().velocity[3] = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(write_checkpoint(path, body, CheckpointInfo{"run", 1, 0.02, ""}), Error);
  CHECK(read_bytes(path) == before);
  body.state().velocity[3] = 0;
  CHECK_THROWS_AS(write_checkpoint(path, body, CheckpointInfo{"run", -1, 0, ""}), Error);
  std::remove(path.c_str());
}

TEST_CASE("checkpoint: one flipped bit anywhere in the file is refused, never loaded") {
  // The smallest block (one cell, 4.5 kB after a step with plastic strains), so that every
  // byte can be tried through the file in well under a second.
  const std::string path = "coneflow_test_checkpoint_flip.bin";
  Body written = make_block(1);
  advance(written, 1);
  REQUIRE(!written.plastic_strain().empty());
  write_checkpoint(path, written, CheckpointInfo{"run A", 1, 0.02, "payload"});
  const std::string good = read_bytes(path);
  REQUIRE(good.size() > 1000);
  Body target = make_block(1);
  const Vector before = flat_stress(target);
  // The 8 tag bytes of the trailer mark a sealed file; a changed tag reads as "no seal" (an
  // unsealed or foreign file), every other byte as a checksum mismatch.
  const std::size_t tag_begin = good.size() - detail::seal_trailer_size;
  std::size_t refused_count = 0;
  for (std::size_t i = 0; i < good.size(); ++i) {
    std::string bad = good;
    bad[i] = static_cast<char>(bad[i] ^ (1 << (i % 8)));
    // A new file each time: rewriting one in place makes ext4 flush it at every close (its
    // guard for truncate-and-rewrite), 4 ms a time.
    std::remove(path.c_str());
    write_bytes(path, bad);
    std::string message;
    try {
      read_checkpoint(path, "run A", target);
    } catch (const Error& e) {
      message = e.what();
    }
    const bool in_tag = i >= tag_begin && i < tag_begin + sizeof detail::seal_tag;
    const bool named = message.find(in_tag ? "no seal" : "checksum mismatch") != std::string::npos;
    if (named) ++refused_count;
    if (!named) {  // one message per failure, not one CHECK per byte
      INFO("byte ", i, " of ", good.size(), ": ", message);
      CHECK(named);
    }
  }
  CHECK(refused_count == good.size());
  CHECK(flat_stress(target) == before);
  // The untouched file still loads (the flips above were the only reason for refusal).
  write_bytes(path, good);
  CHECK(read_checkpoint(path, "run A", target).payload == "payload");
  std::remove(path.c_str());
}

TEST_CASE("checkpoint: a file of the other byte order or an older unsealed version is named") {
  const std::string path = "coneflow_test_checkpoint_order.bin";
  Body written = make_block();
  write_checkpoint(path, written, CheckpointInfo{"run A", 0, 0, ""});
  const std::string good = read_bytes(path);
  Body target = make_block();

  // What a machine of the other byte order writes: every multi-byte field swapped. Only the
  // trailer's fields matter for the refusal (marker, length, CRC), so swap those.
  std::string swapped = good;
  const std::size_t t = good.size() - detail::seal_trailer_size;
  std::reverse(swapped.begin() + static_cast<std::ptrdiff_t>(t + 8),
               swapped.begin() + static_cast<std::ptrdiff_t>(t + 12));
  std::reverse(swapped.begin() + static_cast<std::ptrdiff_t>(t + 12),
               swapped.begin() + static_cast<std::ptrdiff_t>(t + 20));
  std::reverse(swapped.begin() + static_cast<std::ptrdiff_t>(t + 20), swapped.end());
  write_bytes(path, swapped);
  CHECK_THROWS_WITH_AS(read_checkpoint(path, "run A", target),
                       doctest::Contains("big-endian machine and this one is little-endian"), Error);

  // Version 1 wrote the same fields without a seal.
  write_bytes(path, detail::unseal(path, good));
  CHECK_THROWS_WITH_AS(read_checkpoint(path, "run A", target), doctest::Contains("no seal"), Error);
  // A sealed file of someone else's format.
  write_bytes(path, detail::seal("coneflow-simulation, other fields"));
  CHECK_THROWS_WITH_AS(read_checkpoint(path, "run A", target),
                       doctest::Contains("not a coneflow checkpoint"), Error);
  std::remove(path.c_str());
}

TEST_CASE("checkpoint: the seal is CRC-32 and gives back the payload exactly") {
  // The catalogued check value of CRC-32/ISO-HDLC (zip, PNG): "123456789" -> 0xCBF43926.
  CHECK(detail::crc32("123456789", 9) == 0xCBF43926u);
  // Continuing a CRC over a second part equals the CRC of the whole.
  CHECK(detail::crc32("6789", 4, detail::crc32("12345", 5)) == 0xCBF43926u);
  // Slicing by 8 against the byte-wise definition, at every length and alignment up to 40.
  auto bytewise = [](const std::string& s) {
    std::uint32_t c = 0xFFFFFFFFu;
    for (unsigned char b : s) {
      c ^= b;
      for (int k = 0; k < 8; ++k) c = (c & 1u) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
    }
    return ~c;
  };
  std::string text;
  for (int i = 0; i < 48; ++i) text += static_cast<char>((i * 97 + 13) & 0xFF);
  for (std::size_t start = 0; start < 8; ++start)
    for (std::size_t n = 0; n <= 40; ++n)
      CHECK(detail::crc32(text.data() + start, n) == bytewise(text.substr(start, n)));
  for (const std::string payload : {std::string(), std::string("x"), std::string(1000, '\0')}) {
    const std::string sealed = detail::seal(payload);
    CHECK(sealed.size() == payload.size() + detail::seal_trailer_size);
    CHECK(detail::unseal("p", sealed) == payload);
  }
  CHECK_THROWS_WITH_AS(detail::unseal("short.bin", "abc", "simulation checkpoint"),
                       doctest::Contains("simulation checkpoint 'short.bin' (3 bytes) has no seal"),
                       Error);
}

TEST_CASE("checkpoint: a failed write keeps the previous checkpoint; a resume clears leftovers") {
  namespace cfs = std::filesystem;
  const cfs::path dir = cfs::temp_directory_path() /
                        ("coneflow_checkpoint_test_" + std::to_string(::getpid()));
  cfs::remove_all(dir);
  cfs::create_directories(dir);
  const std::string path = (dir / "checkpoint.bin").string();
  Body body = make_block();
  write_checkpoint(path, body, CheckpointInfo{"run", 0, 0, ""});
  const std::string before = read_bytes(path);

  // A directory that does not exist: the error names the path.
  const std::string nowhere = (dir / "missing" / "checkpoint.bin").string();
  CHECK_THROWS_WITH_AS(write_checkpoint(nowhere, body, CheckpointInfo{"run", 1, 0.02, ""}),
                       doctest::Contains(nowhere.c_str()), Error);
  // The path taken by a directory: the rename fails, the directory stays.
  const std::string taken = (dir / "taken").string();
  cfs::create_directories(taken);
  CHECK_THROWS_AS(write_checkpoint(taken, body, CheckpointInfo{"run", 1, 0.02, ""}), Error);
  CHECK(cfs::is_directory(taken));
  CHECK(read_bytes(path) == before);

  // A writer killed mid-file left its temporary (any pid not alive, or ours but not a live
  // write); resuming removes it and reads the checkpoint.
  const std::string leftover = path + ".tmp." + std::to_string(::getpid()) + ".3000000000";
  write_bytes(leftover, before.substr(0, before.size() / 2));
  CHECK(read_checkpoint(path, "run", body).step == 0);
  CHECK(!cfs::exists(leftover));
  std::size_t files = 0;
  for (const auto& e : cfs::directory_iterator(dir)) files += e.is_regular_file() ? 1 : 0;
  CHECK(files == 1);
  cfs::remove_all(dir);
}
