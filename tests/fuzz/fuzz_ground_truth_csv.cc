// A ground-truth CSV (docs/ground_truth.md): both layouts, inferred and given shapes.
#include "fuzz_support.h"
#include "vprfilter/evaluation/ground_truth.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace vprfilter;
  const std::string path = fuzz::WriteInput(data, size, ".csv");
  fuzz::ExpectOnlyErrors([&] { ReadCsvGroundTruth(path); });
  fuzz::ExpectOnlyErrors([&] { ReadCsvGroundTruth(path, 50, 40); });
  return 0;
}
