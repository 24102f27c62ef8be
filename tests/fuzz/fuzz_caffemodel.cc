// A .caffemodel (binary NetParameter) for a fixed small prototxt with every layer kind the Caffe
// importer takes weights for: the blobs' parsing and matching, then a forward pass.
#include "fuzz_support.h"
#include "vprfilter/importers/caffe_importer.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace vprfilter;
  static const std::string prototxt = [] {
    const std::string text = fuzz::kCaffemodelPrototxt;
    return fuzz::WriteInput(reinterpret_cast<const uint8_t*>(text.data()), text.size(),
                            ".prototxt");
  }();
  const std::string path = fuzz::WriteInput(data, size, ".caffemodel");
  fuzz::ExpectOnlyErrors([&] { fuzz::ExerciseNetwork(ImportCaffe(prototxt, path), false); });
  fuzz::ExpectOnlyErrors([&] { ReadBinaryprotoChannelMeans(path); });
  return 0;
}
