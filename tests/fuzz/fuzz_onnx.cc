// An ONNX model: the importer (constant folding, layer mapping), then shape inference and a
// forward pass on a small input where the network allows it.
#include "fuzz_support.h"
#include "vprfilter/importers/onnx_importer.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace vprfilter;
  const std::string path = fuzz::WriteInput(data, size, ".onnx");
  fuzz::ExpectOnlyErrors([&] { fuzz::ExerciseNetwork(ImportOnnx(path), false); });
  return 0;
}
