#include "vprfilter/facade/store_database.h"

#include "vprfilter/core/error.h"
#include "vprfilter/descriptors/pixel_descriptor.h"

namespace vprfilter {

PlaceDatabase PlaceDatabaseFromStore(const DescriptorStore& store) {
  if (store.source().value("descriptor", "") != ToString(DescriptorKind::kCnn) ||
      !store.source().contains("identity") || !store.provenance().contains("describer")) {
    throw Error(store.path() +
                ": a place database needs CNN descriptors made by `vprfilter describe`, got " +
                store.source().dump());
  }
  PlaceDatabase database(store.dim(),
                         DescriptorIdentityFromJson(store.source().at("identity"), store.path()));
  for (const DescriptorShard& shard : store.shards()) {
    database.Add(shard.data, shard.rows,
                 std::vector<std::string>(store.names().begin() + shard.first,
                                          store.names().begin() + shard.first + shard.rows));
  }
  database.SetDescriber(store.provenance().at("describer"), database.identity(), store.path());
  database.metadata()["images"] = store.provenance().value("images", "");
  return database;
}

}  // namespace vprfilter
