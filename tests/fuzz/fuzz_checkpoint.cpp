// libFuzzer target: read_checkpoint. The first byte picks the mode: even, the rest of the
// input is the file as it is (nearly always refused by the seal's checksum); odd, the rest is
// sealed first (detail::seal), so that the fields behind the seal are fuzzed too. Any input
// must be refused with coneflow::Error or loaded; a loaded state must be finite.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include <unistd.h>

#include "coneflow/io/checkpoint.hpp"
#include "coneflow/material/drucker_prager.hpp"
#include "coneflow/mesh/box.hpp"

namespace {

using FuzzModel = coneflow::DruckerPrager<coneflow::DruckerPragerFit::Extension>;
using FuzzBody = coneflow::IncrementalSolver<coneflow::P2P1, FuzzModel>;

FuzzBody& body() {
  // One cell (6 tetrahedra): the corpus' checkpoints are written for this body.
  static FuzzBody b(coneflow::make_fe_space<coneflow::P2P1>(coneflow::box_mesh(
                        Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones(), 1, 1, 1)),
                    FuzzModel(1e6, 0.3, 2e3, 0.5), 1800);
  return b;
}

// In a directory of its own (read_checkpoint scans the file's directory for stale temporaries)
// on tmpfs where there is one (no disk writes at every execution).
const std::string& path() {
  static const std::string p = [] {
    namespace fs = std::filesystem;
    const fs::path base = fs::is_directory("/dev/shm") ? fs::path("/dev/shm") : fs::temp_directory_path();
    const fs::path dir = base / ("coneflow_fuzz_checkpoint_" + std::to_string(::getpid()));
    fs::create_directories(dir);
    return (dir / "checkpoint.bin").string();
  }();
  return p;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const bool seal = (data[0] & 1) != 0;
  std::string bytes(reinterpret_cast<const char*>(data + 1), size - 1);
  if (seal) bytes = coneflow::detail::seal(std::move(bytes));
  {
    std::remove(path().c_str());  // a new file, not one truncated and rewritten (ext4 flushes those)
    std::ofstream out(path(), std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  }
  try {
    coneflow::read_checkpoint(path(), "fuzz", body());
  } catch (const coneflow::Error&) {
    return 0;
  }
  if (!body().displacement().allFinite() || !body().space().nodes.allFinite()) std::abort();
  return 0;
}
