#pragma once

// One ONNX backend node test (libonnx-testdata's data/node/test_*/) run through vprfilter:
// model.onnx plus test_data_set_N/{input,output}_K.pb, each a serialized onnx::TensorProto.

#include <set>
#include <string>
#include <utility>
#include <vector>

namespace vprfilter::conformance {

// numpy.testing.assert_allclose as ONNX's backend runner calls it for node tests
// (onnx/backend/test/case/node/__init__.py): |actual - expected| <= atol + rtol * |expected|.
inline constexpr double kRtol = 1e-3;
inline constexpr double kAtol = 1e-7;

enum class Outcome { kPass, kFail, kRefused, kExcluded };
const char* OutcomeName(Outcome outcome);  // "pass" | "fail" | "refused" | "excluded"

struct Result {
  Result(Outcome outcome = Outcome::kExcluded, std::string reason = "")
      : outcome(outcome), reason(std::move(reason)) {}
  Outcome outcome;
  // fail: the largest errors or what went wrong; refused: vprfilter's Error message; excluded:
  // why the test was not run. Empty for pass.
  std::string reason;
  // The inputs after the first, bound as constants (initializers holding their test data).
  std::vector<std::string> bound;
};

// " [bound as constants: W, B]", or empty when nothing was bound.
std::string BoundText(const Result& result);

// What the table and the gate need to know about a test without running it.
struct NodeTestInfo {
  std::string name;           // folder name, "test_conv_with_strides_padding"
  std::string dir;            // folder path
  std::set<std::string> ops;  // every op type of the graph (default domain or not)
  // The op the test is about: the graph's op other than Constant (node tests have one); for
  // "<base>_expanded" (the op's function body) the op of <base>.
  std::string op;
};

// Reads model.onnx of `dir` for its op types (none when it cannot be read; RunNodeTest says why).
NodeTestInfo ReadNodeTestInfo(const std::string& dir);

// The test folders under `data_dir` (test_*/ with a model.onnx), sorted by name, with `op` set.
std::vector<NodeTestInfo> ListNodeTests(const std::string& data_dir);

// Runs one test in this process. Inputs after the first are bound as constants (initializers
// holding their test data) in a temporary copy of the model written into `temp_dir`, because
// vprfilter's Network takes one runtime input. Never throws: every error becomes the Result.
Result RunNodeTest(const NodeTestInfo& test, const std::string& temp_dir);

}  // namespace vprfilter::conformance
