#include "vprfilter/facade/place_database.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include <fmt/format.h>

#include "vprfilter/core/error.h"
#include "vprfilter/matching/cosine_distance.h"

namespace vprfilter {

void PlaceSearchOptions::Check() const {
  if (k < 1) throw Error("PlaceSearchOptions::k must be >= 1, got " + std::to_string(k));
  if (window < 0) {
    throw Error("PlaceSearchOptions::window must be >= 0, got " + std::to_string(window));
  }
  if (block_size < 1) {
    throw Error("PlaceSearchOptions::block_size must be >= 1, got " + std::to_string(block_size));
  }
  index.Check();
}

PlaceDatabase::PlaceDatabase(int64_t dim, DescriptorIdentity identity)
    : dim_(dim), identity_(std::move(identity)), descriptors_(Shape{0, dim}) {
  if (dim < 1) throw Error("PlaceDatabase: dim must be >= 1, got " + std::to_string(dim));
  if (identity_.dim == 0) identity_.dim = dim;
  if (identity_.dim != dim) {
    throw Error("PlaceDatabase: identity.dim " + std::to_string(identity_.dim) +
                " differs from dim " + std::to_string(dim));
  }
}

PlaceDatabase::PlaceDatabase(const Describer& describer)
    : PlaceDatabase(describer.dim(), describer.identity()) {
  describer_ = describer.ToJson();
}

void PlaceDatabase::SetDescriber(const Describer& describer) {
  SetDescriber(describer.ToJson(), describer.identity(), "PlaceDatabase::SetDescriber");
}

void PlaceDatabase::SetDescriber(const nlohmann::json& record, const DescriptorIdentity& identity,
                                 const std::string& where) {
  Describer::OptionsFromJson(record, where);  // Error naming `where` for a malformed record
  if (identity.dim != dim_) {
    throw Error(fmt::format("{}: the describer's descriptors have length {}, the database's {}",
                            where, identity.dim, dim_));
  }
  // Rows made by another describer must not be labelled as this one's.
  if (size() > 0 && !identity_.empty()) {
    const std::string mismatch = IdentityMismatch("this database", identity_, identity);
    if (!mismatch.empty()) throw Error(where + ": " + mismatch);
  }
  identity_ = identity;
  describer_ = record;
}

void PlaceDatabase::Add(const float* descriptors, int64_t count,
                        const std::vector<std::string>& names) {
  if (dim_ < 1) throw Error("PlaceDatabase::Add: the database has no dimension (default-made)");
  if (count < 0) throw Error("PlaceDatabase::Add: count must be >= 0");
  if (!names.empty() && static_cast<int64_t>(names.size()) != count) {
    throw Error("PlaceDatabase::Add: " + std::to_string(names.size()) + " names for " +
                std::to_string(count) + " descriptors");
  }
  if (count == 0) return;
  if (descriptors == nullptr) throw Error("PlaceDatabase::Add: null descriptors");
  const int64_t n = count * dim_;
  for (int64_t i = 0; i < n; ++i) {
    if (!std::isfinite(descriptors[i])) {
      throw Error("PlaceDatabase::Add: descriptor " + std::to_string(i / dim_) + " value " +
                  std::to_string(i % dim_) + " is not finite");
    }
  }
  // The index grows in a copy, so copies of this database that share the old one keep it, and a
  // failure leaves this database as it was.
  std::shared_ptr<const PlaceIndex> grown;
  if (index_) {
    auto copy = std::make_shared<PlaceIndex>(
        PlaceIndex::Deserialize(index_->Serialize(), index_->info(), "PlaceDatabase::Add"));
    copy->Add(descriptors, count);
    grown = std::move(copy);
  }
  if (mapped_ != nullptr) {  // a loaded database: its rows become its own before they grow
    descriptors_ = Tensor({size(), dim_}, std::vector<float>(mapped_, mapped_ + size() * dim_));
    mapped_ = nullptr;
    mapping_.reset();
  }
  std::vector<float>& values = descriptors_.values();
  values.insert(values.end(), descriptors, descriptors + n);
  if (grown) index_ = std::move(grown);
  const int64_t first = size();
  for (int64_t i = 0; i < count; ++i) {
    names_.push_back(names.empty() ? std::to_string(first + i) : names[i]);
  }
  descriptors_.Reshape({size(), dim_});
  const std::vector<float> inverse =
      InverseRowNorms(descriptors, count, dim_, norms_.zero_norm_count);
  norms_.inverse.insert(norms_.inverse.end(), inverse.begin(), inverse.end());
}

void PlaceDatabase::Add(const Tensor& descriptors, const std::vector<std::string>& names) {
  if (descriptors.rank() != 2 || descriptors.dim(1) != dim_) {
    throw Error("PlaceDatabase::Add: expected N x " + std::to_string(dim_) + " descriptors, got " +
                ShapeToString(descriptors.shape()));
  }
  Add(descriptors.data(), descriptors.dim(0), names);
}

void PlaceDatabase::BuildIndex(const PlaceIndexOptions& options) {
  if (size() == 0) throw Error("PlaceDatabase::BuildIndex: the database is empty");
  index_ = std::make_shared<const PlaceIndex>(PlaceIndex::Build(Rows(), options));
}

ReferenceRows PlaceDatabase::Rows() const {
  ReferenceRows rows(dim_);
  rows.Append(descriptors(), size());
  return rows;
}

void PlaceDatabase::AttachIndex(std::shared_ptr<const PlaceIndex> index) {
  if (index == nullptr) throw Error("PlaceDatabase::AttachIndex: null index");
  if (index->size() != size() || index->dim() != dim_) {
    throw Error(fmt::format(
        "PlaceDatabase::AttachIndex: the index holds {} references of length {}, the database {} "
        "of length {}",
        index->size(), index->dim(), size(), dim_));
  }
  index_ = std::move(index);
}

TopMatchResult PlaceDatabase::Match(const Tensor& queries, const TopMatchOptions& options,
                                    const IndexSearchOptions& search) const {
  if (size() == 0) throw Error("PlaceDatabase: the database is empty");
  if (queries.rank() != 2 || queries.dim(1) != dim_) {
    throw Error("PlaceDatabase: expected queries of shape Q x " + std::to_string(dim_) + ", got " +
                ShapeToString(queries.shape()));
  }
  if (index_ && !options.keep_distances) {
    return IndexedTopMatches(*index_, queries, Rows(), norms_, options, search);
  }
  return BlockedTopMatches(queries, Rows(), norms_, options);
}

PlaceSearchResult PlaceDatabase::Search(const float* queries, int64_t num_queries,
                                        const PlaceSearchOptions& options) const {
  options.Check();
  if (num_queries < 0) throw Error("PlaceDatabase::Search: num_queries must be >= 0");
  if (num_queries > 0 && queries == nullptr) throw Error("PlaceDatabase::Search: null queries");
  Tensor q({num_queries, dim_});
  std::copy(queries, queries + num_queries * dim_, q.data());
  TopMatchOptions match;
  match.k = options.k;
  match.window = options.window;
  match.block_size = options.block_size;
  match.distance = options.distance;
  const TopMatchResult matches = Match(q, match, options.index);
  PlaceSearchResult result;
  result.num_queries = num_queries;
  result.k = std::min(options.k, size());
  result.zero_norm_count = matches.zero_norm_count;
  result.distances.reserve(num_queries * result.k);
  result.indices.reserve(num_queries * result.k);
  for (const QueryMatch& m : matches.matches) {
    result.indices.insert(result.indices.end(), m.top.begin(), m.top.end());
    result.distances.insert(result.distances.end(), m.top_distances.begin(), m.top_distances.end());
    result.quality.push_back(m.quality);
  }
  return result;
}

Tensor PlaceDatabase::Distances(const float* queries, int64_t num_queries,
                                DistanceKind distance) const {
  if (num_queries < 0) throw Error("PlaceDatabase::Distances: num_queries must be >= 0");
  Tensor rows({num_queries, dim_});
  if (num_queries > 0) std::copy_n(queries, rows.size(), rows.data());
  TopMatchOptions options;
  options.k = 1;
  options.window = 0;
  options.keep_distances = true;
  options.distance = distance;
  return Match(rows, options).distances;
}

void PlaceDatabase::CheckCompatible(const DescriptorIdentity& describer,
                                    const std::string& what) const {
  const std::string mismatch = IdentityMismatch(what, identity_, describer);
  if (!mismatch.empty()) throw Error(mismatch);
}

}  // namespace vprfilter
