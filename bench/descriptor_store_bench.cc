// Descriptor stores (issue 10 item 2): R random references x D written as N shards of a
// descriptor store (one shard in memory at a time, as N describe runs would), then Q queries
// matched against the memory-mapped store by BlockedTopMatches, against the same rows copied into
// one Tensor (what a .npy reader does), checked identical. Prints seconds and the process's
// anonymous (heap) memory, which the mapped path does not grow: the shards' pages are the page
// cache's, dropped under memory pressure. Usage:
// descriptor_store_bench [R [Q [D [N [DIR]]]]] (default 100000 200 2560 4 /tmp).

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>

#include "bench_util.h"
#include "vprfilter/descriptors/descriptor_store.h"
#include "vprfilter/matching/top_matches.h"

namespace {

using vprfilter::bench::Clock;
using vprfilter::bench::Seconds;

// A line of /proc/self/status in MiB ("RssAnon", "RssFile", "VmHWM").
double StatusMiB(const std::string& key) {
  std::ifstream in("/proc/self/status");
  for (std::string line; std::getline(in, line);) {
    if (line.rfind(key + ":", 0) == 0) return std::atof(line.c_str() + key.size() + 1) / 1024.0;
  }
  return -1;
}

bool Same(const vprfilter::TopMatchResult& a, const vprfilter::TopMatchResult& b) {
  if (a.matches.size() != b.matches.size()) return false;
  for (size_t q = 0; q < a.matches.size(); ++q) {
    if (a.matches[q].top != b.matches[q].top ||
        a.matches[q].top_distances != b.matches[q].top_distances ||
        a.matches[q].quality != b.matches[q].quality) {
      return false;
    }
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace vprfilter;
  const int64_t r = argc > 1 ? std::atoll(argv[1]) : 100000;
  const int64_t q = argc > 2 ? std::atoll(argv[2]) : 200;
  const int64_t d = argc > 3 ? std::atoll(argv[3]) : 2560;
  const int64_t n = argc > 4 ? std::atoll(argv[4]) : 4;
  const std::filesystem::path dir = std::filesystem::path(argc > 5 ? argv[5] : "/tmp") /
                                    ("vprfilter_store_bench_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string manifest = (dir / "store.json").string();
  std::printf("references %lld x D %lld (%.0f MiB) in %lld shards, queries %lld\n",
              static_cast<long long>(r), static_cast<long long>(d), r * d * 4.0 / (1 << 20),
              static_cast<long long>(n), static_cast<long long>(q));

  DescriptorStoreInfo info;
  info.dim = d;
  info.batch_size = 16;
  for (int64_t i = 0; i < r; ++i) info.names.push_back("img" + std::to_string(i) + ".png");
  info.source = {{"descriptor", "cnn"}, {"bench", "random"}};
  auto start = Clock::now();
  for (int64_t i = 0; i < n; ++i) {
    const RowRange rows = ShardRows(r, info.batch_size, {i, n});
    WriteDescriptorShard(manifest, {i, n}, info,
                         vprfilter::bench::RandomUniform(rows.count, d, 100 + i));
  }
  if (!CompleteDescriptorManifest(manifest, n).empty()) return 1;
  std::printf("write %lld shards + manifest (with SHA-256): %.2f s\n", static_cast<long long>(n),
              Seconds(start));
  const Tensor queries = vprfilter::bench::RandomUniform(q, d, 2);
  const double anon_before = StatusMiB("RssAnon");

  start = Clock::now();
  const DescriptorStore store = DescriptorStore::Open(manifest);
  std::printf("open (manifest + headers + mmap): %.3f s\n", Seconds(start));
  ReferenceRows mapped(store.dim());
  for (const DescriptorShard& s : store.shards()) mapped.Append(s.data, s.rows);
  TopMatchOptions options;
  options.k = 20;
  options.window = 10;
  start = Clock::now();
  const TopMatchResult from_store = BlockedTopMatches(queries, mapped, options);
  const double t_mapped = Seconds(start);
  const double anon_mapped = StatusMiB("RssAnon");
  std::printf("match mapped store: %.2f s  heap +%.0f MiB (mapped file pages resident %.0f MiB)\n",
              t_mapped, anon_mapped - anon_before, StatusMiB("RssFile"));

  start = Clock::now();
  const Tensor all = store.ReadAll();
  const double t_copy = Seconds(start);
  start = Clock::now();
  const TopMatchResult from_memory = BlockedTopMatches(queries, all, options);
  const double t_memory = Seconds(start);
  std::printf("copy to one Tensor: %.2f s; match it: %.2f s  heap +%.0f MiB\n", t_copy, t_memory,
              StatusMiB("RssAnon") - anon_before);
  std::printf("identical top-20 lists, distances and qualities: %s\n",
              Same(from_store, from_memory) ? "yes" : "NO");
  std::filesystem::remove_all(dir);
  return Same(from_store, from_memory) ? 0 : 1;
}
