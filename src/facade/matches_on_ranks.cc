#include "matches_on_ranks.h"

#include <cstring>
#include <memory>
#include <string>

#include <fmt/format.h>

#include "vprfilter/core/error.h"

namespace vprfilter::internal {
namespace {

// A flat little-endian record per query: query, best, distance, quality, n, top[n],
// top_distances[n]; led by the count of queries and the zero-norm count.
class Bytes {
 public:
  template <typename T>
  void Put(const T& value) {
    const size_t at = text.size();
    text.resize(at + sizeof(T));
    std::memcpy(text.data() + at, &value, sizeof(T));
  }
  template <typename T>
  T Take() {
    if (read + sizeof(T) > text.size()) throw Error("MatchOnRanks: a rank's matches are truncated");
    T value;
    std::memcpy(&value, text.data() + read, sizeof(T));
    read += sizeof(T);
    return value;
  }
  std::string text;
  size_t read = 0;
};

std::string MatchesToBytes(const TopMatchResult& result) {
  Bytes out;
  out.Put<int64_t>(static_cast<int64_t>(result.matches.size()));
  out.Put<int64_t>(result.zero_norm_count);
  for (const QueryMatch& m : result.matches) {
    out.Put<int64_t>(m.query);
    out.Put<int64_t>(m.best);
    out.Put<float>(m.distance);
    out.Put<double>(m.quality);
    out.Put<int64_t>(static_cast<int64_t>(m.top.size()));
    for (const int64_t r : m.top) out.Put<int64_t>(r);
    for (const float d : m.top_distances) out.Put<float>(d);
  }
  return std::move(out.text);
}

// Appends one rank's matches, renumbering its queries from `first`.
void AppendMatches(std::string bytes, int64_t first, TopMatchResult& all) {
  Bytes in;
  in.text = std::move(bytes);
  const int64_t count = in.Take<int64_t>();
  all.zero_norm_count += in.Take<int64_t>();
  for (int64_t i = 0; i < count; ++i) {
    QueryMatch m;
    m.query = first + in.Take<int64_t>();
    m.best = in.Take<int64_t>();
    m.distance = in.Take<float>();
    m.quality = in.Take<double>();
    const int64_t n = in.Take<int64_t>();
    if (n < 0 || static_cast<size_t>(n) > in.text.size()) {
      throw Error("MatchOnRanks: a rank's matches are malformed");
    }
    for (int64_t j = 0; j < n; ++j) m.top.push_back(in.Take<int64_t>());
    for (int64_t j = 0; j < n; ++j) m.top_distances.push_back(in.Take<float>());
    all.matches.push_back(std::move(m));
  }
}

}  // namespace

void ShareIndex(Communicator& comm, PlaceDatabase& database) {
  std::string bytes;
  if (comm.rank() == 0 && database.index() != nullptr) {
    const std::vector<uint8_t> index = database.index()->Serialize();
    const std::string info = database.index()->info().dump();
    const uint64_t info_length = info.size();
    bytes.resize(sizeof(info_length));
    std::memcpy(bytes.data(), &info_length, sizeof(info_length));
    bytes += info;
    bytes.append(reinterpret_cast<const char*>(index.data()), index.size());
  }
  bytes = comm.Broadcast(bytes);
  if (comm.rank() == 0 || bytes.empty()) return;
  uint64_t info_length = 0;
  std::memcpy(&info_length, bytes.data(), sizeof(info_length));
  const size_t start = sizeof(info_length) + info_length;
  const nlohmann::json info = nlohmann::json::parse(bytes.substr(sizeof(info_length), info_length));
  std::vector<uint8_t> index(bytes.begin() + static_cast<std::ptrdiff_t>(start), bytes.end());
  database.AttachIndex(std::make_shared<const PlaceIndex>(
      PlaceIndex::Deserialize(std::move(index), info, "rank 0's index")));
}

TopMatchResult MatchOnRanks(Communicator& comm, const PlaceDatabase& database,
                            const Tensor& local_queries, size_t total,
                            const TopMatchOptions& options, const IndexSearchOptions& search) {
  if (options.keep_distances) {
    throw Error("MatchOnRanks: TopMatchOptions::keep_distances needs every query on one rank");
  }
  std::string mine;
  if (local_queries.rank() == 2 && local_queries.dim(0) > 0) {
    mine = MatchesToBytes(database.Match(local_queries, options, search));
  }
  std::vector<std::string> parts = comm.Gather(mine);
  TopMatchResult all;
  if (comm.rank() != 0) return all;
  // Each part's queries are numbered from the end of the previous parts'.
  for (std::string& part : parts) {
    if (part.empty()) continue;
    AppendMatches(std::move(part), static_cast<int64_t>(all.matches.size()), all);
  }
  if (all.matches.size() != total) {
    throw Error(fmt::format("MatchOnRanks: gathered the matches of {} queries of {}",
                            all.matches.size(), total));
  }
  return all;
}

}  // namespace vprfilter::internal
