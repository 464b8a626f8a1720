#pragma once
/// @file
/// The independent solver of the cross-checks: CVXOPT (conelp) run by tools/cvxopt_cbf.py on a
/// CBF file, through CONEFLOW_PYTHON (Debian's python, which has cvxopt). The tool parses CBF
/// with its own code, so a check through it also checks write_cbf. Test helper, not library.

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <system_error>

#include <unistd.h>

#include "coneflow/conic/cbf_writer.hpp"
#include "coneflow/conic/problem.hpp"

namespace coneflow::test {

/// What the CVXOPT tool printed: its status ("optimal", ...), objective (NaN if none) and
/// iteration count (-1 if none); `raw` is the whole output, for the failure message.
struct CvxoptResult {
  bool ran = false;  ///< the tool printed a JSON answer with a status
  std::string status;
  double objective = std::nan("");
  int iterations = -1;
  std::string raw;
};

/// Standard output of a shell command (run with popen; empty if it cannot start).
inline std::string run_command(const std::string& command) {
  std::string out;
  FILE* pipe = popen(command.c_str(), "r");
  if (!pipe) return out;
  char buffer[4096];
  std::size_t got;
  while ((got = std::fread(buffer, 1, sizeof buffer, pipe)) > 0) out.append(buffer, got);
  pclose(pipe);
  return out;
}

/// The raw text of a flat JSON object's field (number, null or string without quotes); empty if
/// absent. Enough for the tool's one-line answer; not a JSON parser.
inline std::string json_field(const std::string& json, const std::string& key) {
  const std::string tag = "\"" + key + "\":";
  std::size_t at = json.find(tag);
  if (at == std::string::npos) return {};
  at += tag.size();
  while (at < json.size() && json[at] == ' ') ++at;
  if (at < json.size() && json[at] == '"') {
    const std::size_t end = json.find('"', at + 1);
    return json.substr(at + 1, end - at - 1);
  }
  std::size_t end = at;
  while (end < json.size() && json[end] != ',' && json[end] != '}') ++end;
  return json.substr(at, end - at);
}

/// Solves the CBF file `cbf_path` with tools/cvxopt_cbf.py --json and reads its answer (the last
/// JSON object of the output).
inline CvxoptResult run_cvxopt(const std::string& cbf_path) {
  const std::string command = std::string(CONEFLOW_PYTHON) + " '" + CONEFLOW_SOURCE_DIR +
                              "/tools/cvxopt_cbf.py' '" + cbf_path + "' --json 2>&1";
  CvxoptResult r;
  r.raw = run_command(command);
  const std::size_t open = r.raw.rfind('{');
  if (open == std::string::npos) return r;
  const std::string json = r.raw.substr(open);
  r.status = json_field(json, "status");
  const std::string objective = json_field(json, "objective");
  if (!objective.empty() && objective != "null") r.objective = std::stod(objective);
  const std::string iterations = json_field(json, "iterations");
  if (!iterations.empty() && iterations != "null") r.iterations = std::stoi(iterations);
  r.ran = !r.status.empty();
  return r;
}

/// Writes `problem` as CBF (write_cbf) to a scratch file `name`.cbf and solves it with CVXOPT;
/// the scratch directory is removed afterwards.
inline CvxoptResult run_cvxopt(const ConicProblem& problem, const std::string& name) {
  namespace fs = std::filesystem;
  const fs::path dir =
      fs::temp_directory_path() / ("coneflow_cvxopt_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string path = (dir / (name + ".cbf")).string();
  write_cbf(problem, path);
  CvxoptResult r = run_cvxopt(path);
  std::error_code ignored;
  fs::remove_all(dir, ignored);
  return r;
}

/// Whether CONEFLOW_PYTHON imports cvxopt, numpy and scipy. CI installs python3-cvxopt: a test
/// REQUIREs this, so a missing one fails loudly instead of skipping.
inline bool cvxopt_available() {
  const std::string out = run_command(std::string(CONEFLOW_PYTHON) +
                                      " -c \"import cvxopt, numpy, scipy; print('cvxopt-ok')\" 2>&1");
  return out.find("cvxopt-ok") != std::string::npos;
}

}  // namespace coneflow::test
