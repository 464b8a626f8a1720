// libFuzzer target: the CBF reader. Any input must parse into a valid problem or throw
// coneflow::Error; a problem that parses must survive a write and read back unchanged in size.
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
  if (back.variables() != model.problem.variables() || back.rows() != model.problem.rows() ||
      back.cones.size() != model.problem.cones.size())
    std::abort();
  return 0;
}
