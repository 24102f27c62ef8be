#include "node_test.h"

#include <onnx/onnx_pb.h>

#include <cxxabi.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <typeinfo>
#include <unordered_set>

#include "vprfilter/core/error.h"
#include "vprfilter/core/tensor.h"
#include "vprfilter/importers/onnx_importer.h"
#include "vprfilter/network/network.h"

namespace vprfilter::conformance {
namespace fs = std::filesystem;
namespace {

template <typename Message>
Message ReadProto(const fs::path& path, const char* what) {
  std::ifstream file(path, std::ios::binary);
  if (!file) throw Error(path.string() + ": cannot open " + what);
  Message message;
  if (!message.ParseFromIstream(&file)) {
    throw Error(path.string() + ": not a serialized " + what);
  }
  return message;
}

// The graph inputs that are not initializers: what a caller must feed.
std::vector<const onnx::ValueInfoProto*> RuntimeInputs(const onnx::GraphProto& graph) {
  std::unordered_set<std::string> initializers;
  for (const auto& t : graph.initializer()) initializers.insert(t.name());
  std::vector<const onnx::ValueInfoProto*> inputs;
  for (const auto& value : graph.input()) {
    if (!initializers.count(value.name())) inputs.push_back(&value);
  }
  return inputs;
}

// Empty for a float32 tensor, otherwise what the value is ("uint8", "a sequence").
std::string NotFloatTensor(const onnx::TypeProto& type) {
  if (type.has_sequence_type()) return "a sequence";
  if (type.has_optional_type()) return "an optional";
  if (type.has_map_type()) return "a map";
  if (!type.has_tensor_type()) return "not a tensor";
  const int elem = type.tensor_type().elem_type();
  if (elem == onnx::TensorProto::FLOAT) return "";
  std::string name = onnx::TensorProto::DataType_Name(elem);
  std::transform(name.begin(), name.end(), name.begin(), ::tolower);
  return name;
}

struct DataSet {
  fs::path dir;
  std::vector<onnx::TensorProto> inputs, outputs;
  Tensor input;                  // inputs[0], decoded once the test is known to be runnable
  std::vector<Tensor> expected;  // outputs, decoded likewise
};

std::vector<DataSet> ReadDataSets(const fs::path& test_dir) {
  std::vector<DataSet> sets;
  for (const auto& entry : fs::directory_iterator(test_dir)) {
    if (entry.is_directory() && entry.path().filename().string().rfind("test_data_set_", 0) == 0) {
      sets.push_back({entry.path(), {}, {}, {}, {}});
    }
  }
  std::sort(sets.begin(), sets.end(), [](auto& a, auto& b) { return a.dir < b.dir; });
  for (DataSet& set : sets) {
    for (const char* kind : {"input", "output"}) {
      auto& tensors = std::string(kind) == "input" ? set.inputs : set.outputs;
      for (int k = 0;; ++k) {
        const fs::path file = set.dir / (std::string(kind) + "_" + std::to_string(k) + ".pb");
        if (!fs::exists(file)) break;
        tensors.push_back(ReadProto<onnx::TensorProto>(file, "onnx::TensorProto"));
      }
    }
  }
  return sets;
}

// Why the test cannot be run by an engine of one float32 input, decided from the model and its
// data before anything runs; empty when it can.
std::string Exclusion(const onnx::ModelProto& model, const std::vector<DataSet>& sets) {
  const auto inputs = RuntimeInputs(model.graph());
  if (inputs.empty()) return "has no runtime input (the engine computes on one input tensor)";
  if (sets.empty()) return "has no test_data_set_N folder";
  const std::string first = NotFloatTensor(inputs[0]->type());
  if (!first.empty()) {
    return "input '" + inputs[0]->name() + "' is " + first + " (the engine computes in float32)";
  }
  for (const auto& output : model.graph().output()) {
    const std::string kind = NotFloatTensor(output.type());
    if (!kind.empty()) {
      return "output '" + output.name() + "' is " + kind + " (the engine computes in float32)";
    }
  }
  for (const DataSet& set : sets) {
    const std::string where = set.dir.filename().string();
    if (set.inputs.size() < inputs.size()) {
      return "input '" + inputs[set.inputs.size()]->name() + "' has no data in " + where +
             " to bind as a constant (the engine takes one runtime input)";
    }
    if (set.outputs.size() != static_cast<size_t>(model.graph().output_size())) {
      return where + " has " + std::to_string(set.outputs.size()) + " outputs for " +
             std::to_string(model.graph().output_size()) + " graph outputs";
    }
  }
  return "";
}

Tensor FloatTensor(const onnx::TensorProto& t, const std::string& what) {
  if (t.data_type() != onnx::TensorProto::FLOAT) {
    throw Error(what + ": expected a float32 tensor, got " +
                onnx::TensorProto::DataType_Name(t.data_type()));
  }
  const Shape shape(t.dims().begin(), t.dims().end());
  const size_t n = static_cast<size_t>(CheckedNumElements(shape, what));
  std::vector<float> values(n);
  if (t.has_raw_data()) {
    if (t.raw_data().size() != n * sizeof(float)) {
      throw Error(what + ": has " + std::to_string(t.raw_data().size()) +
                  " bytes of raw_data for shape " + ShapeToString(shape));
    }
    std::memcpy(values.data(), t.raw_data().data(), n * sizeof(float));  // little-endian host
  } else if (static_cast<size_t>(t.float_data_size()) == n) {
    std::copy(t.float_data().begin(), t.float_data().end(), values.begin());
  } else {
    throw Error(what + ": has " + std::to_string(t.float_data_size()) + " values for shape " +
                ShapeToString(shape));
  }
  return Tensor(shape, std::move(values));
}

void DecodeFloats(std::vector<DataSet>& sets) {
  for (DataSet& set : sets) {
    const std::string where = set.dir.filename().string() + "/";
    set.input = FloatTensor(set.inputs[0], where + "input_0.pb");
    for (size_t k = 0; k < set.outputs.size(); ++k) {
      set.expected.push_back(
          FloatTensor(set.outputs[k], where + "output_" + std::to_string(k) + ".pb"));
    }
  }
}

// The model with every runtime input after the first replaced by an initializer of its data.
onnx::ModelProto BindConstants(const onnx::ModelProto& model, const DataSet& set) {
  onnx::ModelProto bound = model;
  onnx::GraphProto& graph = *bound.mutable_graph();
  const auto inputs = RuntimeInputs(model.graph());
  std::unordered_set<std::string> bind;
  for (size_t k = 1; k < inputs.size(); ++k) {
    onnx::TensorProto& t = *graph.add_initializer();
    t = set.inputs[k];
    t.set_name(inputs[k]->name());
    bind.insert(inputs[k]->name());
  }
  auto& list = *graph.mutable_input();
  list.erase(std::remove_if(list.begin(), list.end(),
                            [&](const onnx::ValueInfoProto& v) { return bind.count(v.name()); }),
             list.end());
  return bound;
}

// assert_allclose's test (NaN equals NaN, as numpy's default), with the largest absolute and
// relative errors over the values that are numbers in both.
std::string Compare(const std::string& name, const Tensor& actual, const Tensor& expected) {
  if (actual.shape() != expected.shape()) {
    return "output '" + name + "' has shape " + ShapeToString(actual.shape()) + ", expected " +
           ShapeToString(expected.shape());
  }
  int64_t bad = 0, nan = 0;
  double max_abs = 0, max_rel = 0;
  for (int64_t i = 0; i < actual.size(); ++i) {
    const double a = actual.data()[i], e = expected.data()[i];
    if ((std::isnan(a) && std::isnan(e)) || a == e) continue;
    if (std::isnan(a) || std::isnan(e)) {
      ++bad, ++nan;
      continue;
    }
    const double diff = std::fabs(a - e);
    if (!(diff <= kAtol + kRtol * std::fabs(e))) ++bad;
    max_abs = std::max(max_abs, diff);
    if (e != 0) max_rel = std::max(max_rel, diff / std::fabs(e));
  }
  if (bad == 0) return "";
  char text[200];
  std::snprintf(text, sizeof text,
                "%lld of %lld values differ (%lld NaN against a number): max abs error %.2g, "
                "max rel error %.2g",
                static_cast<long long>(bad), static_cast<long long>(actual.size()),
                static_cast<long long>(nan), max_abs, max_rel);
  return "output '" + name + "': " + text;
}

std::string Demangled(const char* name) {
  int status = 0;
  char* text = abi::__cxa_demangle(name, nullptr, nullptr, &status);
  std::string result = status == 0 ? text : name;
  std::free(text);
  return result;
}

void ReplaceAll(std::string& text, const std::string& from, const std::string& to) {
  for (size_t at = text.find(from); at != std::string::npos; at = text.find(from, at + to.size())) {
    text.replace(at, from.size(), to);
  }
}

// Runs the data sets of an already checked test; throws what the importer or engine throws.
Result RunDataSets(const onnx::ModelProto& model, const std::vector<DataSet>& sets,
                   const fs::path& temp_model) {
  std::vector<std::string> outputs;
  for (const auto& output : model.graph().output()) outputs.push_back(output.name());
  for (const DataSet& set : sets) {
    {
      std::ofstream file(temp_model, std::ios::binary | std::ios::trunc);
      if (!BindConstants(model, set).SerializeToOstream(&file) || !file.flush()) {
        throw std::runtime_error(temp_model.string() + ": cannot write the bound model");
      }
    }
    Network network(ImportOnnx(temp_model.string()), NetworkOptions{1});
    const std::vector<Tensor> results = network.Forward(set.input, outputs);
    for (size_t k = 0; k < outputs.size(); ++k) {
      const std::string error = Compare(outputs[k], results[k], set.expected[k]);
      if (!error.empty()) return {Outcome::kFail, error};
    }
  }
  return {Outcome::kPass, ""};
}

}  // namespace

const char* OutcomeName(Outcome outcome) {
  switch (outcome) {
    case Outcome::kPass:
      return "pass";
    case Outcome::kFail:
      return "fail";
    case Outcome::kRefused:
      return "refused";
    case Outcome::kExcluded:
      return "excluded";
  }
  return "?";
}

std::string BoundText(const Result& result) {
  if (result.bound.empty()) return "";
  std::string text = " [bound as constants:";
  for (size_t i = 0; i < result.bound.size(); ++i) text += (i ? ", " : " ") + result.bound[i];
  return text + "]";
}

NodeTestInfo ReadNodeTestInfo(const std::string& dir) {
  NodeTestInfo info;
  info.dir = dir;
  info.name = fs::path(dir).filename().string();
  onnx::ModelProto model;
  try {
    model = ReadProto<onnx::ModelProto>(fs::path(dir) / "model.onnx", "ONNX model");
  } catch (const Error&) {
    return info;  // no ops; RunNodeTest reports why
  }
  for (const auto& node : model.graph().node()) info.ops.insert(node.op_type());
  for (const std::string& op : info.ops) {
    if (op != "Constant" || info.ops.size() == 1) info.op = op;
  }
  return info;
}

std::vector<NodeTestInfo> ListNodeTests(const std::string& data_dir) {
  std::vector<NodeTestInfo> tests;
  for (const auto& entry : fs::directory_iterator(data_dir)) {
    if (entry.path().filename().string().rfind("test_", 0) == 0 &&
        fs::exists(entry.path() / "model.onnx")) {
      tests.push_back(ReadNodeTestInfo(entry.path().string()));
    }
  }
  std::sort(tests.begin(), tests.end(), [](auto& a, auto& b) { return a.name < b.name; });
  const std::string suffix = "_expanded";
  for (NodeTestInfo& test : tests) {
    if (test.name.size() <= suffix.size() ||
        test.name.compare(test.name.size() - suffix.size(), suffix.size(), suffix) != 0) {
      continue;
    }
    const std::string base = test.name.substr(0, test.name.size() - suffix.size());
    const auto it = std::lower_bound(tests.begin(), tests.end(), base,
                                     [](auto& t, const std::string& n) { return t.name < n; });
    if (it != tests.end() && it->name == base) test.op = it->op;
  }
  return tests;
}

Result RunNodeTest(const NodeTestInfo& test, const std::string& temp_dir) {
  onnx::ModelProto model;
  std::vector<DataSet> sets;
  try {
    model = ReadProto<onnx::ModelProto>(fs::path(test.dir) / "model.onnx", "ONNX model");
    sets = ReadDataSets(test.dir);
  } catch (const std::exception& e) {
    return {Outcome::kExcluded, std::string("test data unreadable: ") + e.what()};
  }
  if (std::string reason = Exclusion(model, sets); !reason.empty()) {
    return {Outcome::kExcluded, reason};
  }
  try {
    DecodeFloats(sets);
  } catch (const std::exception& e) {
    return {Outcome::kExcluded, std::string("test data unreadable: ") + e.what()};
  }
  const fs::path temp_model = fs::path(temp_dir) / (test.name + ".onnx");
  const auto inputs = RuntimeInputs(model.graph());
  std::vector<std::string> bound;
  for (size_t k = 1; k < inputs.size(); ++k) bound.push_back(inputs[k]->name());
  Result result;
  try {
    result = RunDataSets(model, sets, temp_model);
  } catch (const Error& e) {
    result = {Outcome::kRefused, e.what()};
  } catch (const std::exception& e) {
    // The library reports every failure as Error; anything else is a bug to see.
    result = {Outcome::kFail, "threw " + Demangled(typeid(e).name()) + ": " + e.what()};
  }
  std::error_code ignored;
  fs::remove(temp_model, ignored);
  // Messages name the temporary copy; the table must not depend on where it was written.
  ReplaceAll(result.reason, temp_model.string(), "model.onnx");
  result.bound = std::move(bound);
  return result;
}

}  // namespace vprfilter::conformance
