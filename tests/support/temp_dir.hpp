#pragma once
// A scratch directory of this test process: the system temporary directory / (name + "_" + pid),
// so that two test runs at once (two build trees, ctest -j, a developer's run next to CI's) never
// write into or remove each other's files.

#include <filesystem>
#include <string>

#include <unistd.h>

namespace coneflow {
namespace test {

/// temp_directory_path() / "NAME_PID" (not created, not removed: the caller does both).
inline std::filesystem::path process_temp_dir(const std::string& name) {
  return std::filesystem::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
}

}  // namespace test
}  // namespace coneflow
