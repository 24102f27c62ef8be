// A place database file (docs/database_format.md): header, names, descriptors, the optional
// FAISS index, and a search over what loaded.
#include <vector>

#include "fuzz_support.h"
#include "vprfilter/facade/place_database.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace vprfilter;
  const std::string path = fuzz::WriteInput(data, size, ".vprdb");
  fuzz::ExpectOnlyErrors([&] {
    const PlaceDatabase database = PlaceDatabase::Load(path);
    if (database.size() == 0 || database.dim() <= 0 || database.dim() > 4096) return;
    const std::vector<float> query(database.dim(), 0.5f);
    database.Search(query.data(), 1);
  });
  return 0;
}
