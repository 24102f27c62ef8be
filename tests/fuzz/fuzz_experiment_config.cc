// An experiment config (docs/experiment.md): every key checked for type and range.
#include "fuzz_support.h"
#include "vprfilter/experiment/experiment.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace vprfilter;
  const std::string path = fuzz::WriteInput(data, size, ".json");
  fuzz::ExpectOnlyErrors([&] { ReadExperimentConfig(path); });
  return 0;
}
