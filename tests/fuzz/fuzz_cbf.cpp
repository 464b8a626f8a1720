// libFuzzer target: the CBF reader. Any input must parse into a valid problem or throw
// coneflow::Error; a problem that parses must be written and read back bit for bit.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <sstream>
#include <string>

#include "coneflow/conic/cbf.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  coneflow::CbfReadOptions options;
  options.max_size = 100000;  // as the reader's documentation advises a fuzzer to
  coneflow::CbfModel model;
  try {
    std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
    model = coneflow::parse_cbf_model(in, "fuzz.cbf", options);
  } catch (const coneflow::Error&) {
    return 0;  // a clear refusal is the right answer to bad input
  }
  model.problem.validate();  // the reader promises a valid problem: an Error here escapes
  std::ostringstream out;
  coneflow::write_cbf(model.problem, out);
  std::istringstream again(out.str());
  const coneflow::ConicProblem back = coneflow::parse_cbf(again, "fuzz-roundtrip.cbf", options);
  // The reader's promise: read(write(read(file))) == read(file), to the last bit.
  const coneflow::ConicProblem& p = model.problem;
  if (back.variables() != p.variables() || back.rows() != p.rows() ||
      back.cones.size() != p.cones.size() || back.objective_constant != p.objective_constant)
    std::abort();
  for (std::size_t i = 0; i < p.cones.size(); ++i)
    if (back.cones[i].kind != p.cones[i].kind || back.cones[i].dim != p.cones[i].dim) std::abort();
  for (coneflow::Index i = 0; i < p.rows(); ++i)
    if (back.b[i] != p.b[i]) std::abort();
  for (coneflow::Index j = 0; j < p.variables(); ++j)
    if (back.q[j] != p.q[j]) std::abort();
  coneflow::SparseMatrix difference = back.A - p.A;
  difference.prune(0.0);
  if (difference.nonZeros() != 0) std::abort();
  return 0;
}
