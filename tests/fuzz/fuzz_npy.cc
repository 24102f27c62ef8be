// A .npy file: the header check, the tensor reader and the ground-truth reader on top of it.
#include "fuzz_support.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/evaluation/ground_truth.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace vprfilter;
  const std::string path = fuzz::WriteInput(data, size, ".npy");
  fuzz::ExpectOnlyErrors([&] { ReadNpyHeader(path); });
  fuzz::ExpectOnlyErrors([&] {
    const Tensor t = ReadNpy(path);
    double sum = 0;  // touch every value, so that a short buffer is a finding
    for (int64_t i = 0; i < t.size(); ++i) sum += t.data()[i];
    (void)sum;
  });
  fuzz::ExpectOnlyErrors([&] { ReadNpyGroundTruth(path); });
  return 0;
}
