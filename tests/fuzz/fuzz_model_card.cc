// A model card (docs/model_cards.md): keys, types and ranges, and the weights it resolves to.
#include "fuzz_support.h"
#include "vprfilter/model/model_card.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace vprfilter;
  const std::string path = fuzz::WriteInput(data, size, ".json");
  fuzz::ExpectOnlyErrors([&] { IsModelCard(path); });
  fuzz::ExpectOnlyErrors([&] { ReadModelCard(path); });
  return 0;
}
