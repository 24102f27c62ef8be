// A Caffe deploy.prototxt: the text importer, then shape inference, random weights and a forward
// pass on a small input where the network allows it.
#include "fuzz_support.h"
#include "vprfilter/importers/caffe_importer.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace vprfilter;
  const std::string path = fuzz::WriteInput(data, size, ".prototxt");
  fuzz::ExpectOnlyErrors([&] { fuzz::ExerciseNetwork(ImportCaffePrototxt(path), true); });
  return 0;
}
