// A MATLAB .mat file through matio: the ground-truth reader and the authors' filter import.
#include "fuzz_support.h"
#include "vprfilter/calibration/mat_filter_import.h"
#include "vprfilter/evaluation/ground_truth.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace vprfilter;
  const std::string path = fuzz::WriteInput(data, size, ".mat");
  fuzz::ExpectOnlyErrors([&] { ReadMatGroundTruth(path); });
  fuzz::ExpectOnlyErrors([&] { ImportMatFilter(path); });
  return 0;
}
