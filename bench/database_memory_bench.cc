// Memory of a loaded place database, exact and with an approximate index (issue 10). Builds a
// database of R clustered references (clustered_data.h, seeds 1 and 2), saves it once without and
// once with the index, and in a fresh process for each loads it and matches Q queries (top 10,
// window 10, as `localize`). Reports the growth, from before the load, of the process's own
// memory (RssAnon: index, norms, names, search buffers) and the database file's resident mapped
// pages (its Rss in /proc/self/smaps: page cache the kernel drops under memory pressure, since the
// descriptors are memory-mapped), against the exact index's R x D float32 bytes.
//
//   database_memory_bench [R [Q [D [centres [factory [nprobe [dir]]]]]]]
//     default 1000000 1000 256 10000 "IVF4096,PQ32" 1 /tmp
//   database_memory_bench --search DB QUERIES.npy nprobe   (the measured child)

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>

#include "bench_util.h"
#include "clustered_data.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/facade/place_database.h"

namespace {

namespace fs = std::filesystem;
using vprfilter::bench::Clock;

// kB values of /proc/self/status (VmHWM, RssAnon).
std::map<std::string, double> Status() {
  std::map<std::string, double> out;
  std::ifstream in("/proc/self/status");
  for (std::string line; std::getline(in, line);) {
    const size_t colon = line.find(':');
    if (colon == std::string::npos) continue;
    const std::string key = line.substr(0, colon);
    if (key == "VmHWM" || key == "RssAnon") out[key] = std::atof(line.c_str() + colon + 1);
  }
  return out;
}

// kB of `file`'s pages resident in this process's mappings (/proc/self/smaps).
double MappedFileRss(const std::string& file) {
  const std::string target = fs::canonical(file).string();
  std::ifstream in("/proc/self/smaps");
  double kb = 0;
  bool inside = false;
  for (std::string line; std::getline(in, line);) {
    const size_t space = line.find(' ');
    if (!line.empty() && std::isxdigit(static_cast<unsigned char>(line[0])) &&
        line.find('-') < space) {
      // A mapping's first line: "start-end perms offset dev inode   path".
      inside = line.size() >= target.size() &&
               line.compare(line.size() - target.size(), target.size(), target) == 0;
    } else if (inside && line.rfind("Rss:", 0) == 0) {
      kb += std::atof(line.c_str() + 4);
    }
  }
  return kb;
}

int Search(const std::string& db_path, const std::string& queries_path, int64_t nprobe) {
  const vprfilter::Tensor queries = vprfilter::ReadNpy(queries_path);
  const auto before = Status();
  auto start = Clock::now();
  const vprfilter::PlaceDatabase db = vprfilter::PlaceDatabase::Load(db_path);
  const double load_s = std::chrono::duration<double>(Clock::now() - start).count();
  const auto loaded = Status();
  const double file_loaded = MappedFileRss(db_path);
  vprfilter::TopMatchOptions options;
  options.k = 10;
  options.window = 10;
  vprfilter::IndexSearchOptions search;
  search.nprobe = nprobe;
  start = Clock::now();
  const vprfilter::TopMatchResult r = db.Match(queries, options, search);
  const double search_s = std::chrono::duration<double>(Clock::now() - start).count();
  const auto after = Status();
  const double file_searched = MappedFileRss(db_path);
  // One line for the parent, in MiB: own memory grown since before the load, file pages resident.
  std::printf("%.2f %.2f %.1f %.1f %.1f %.1f %.1f %lld\n", load_s, search_s,
              (loaded.at("RssAnon") - before.at("RssAnon")) / 1024, file_loaded / 1024,
              (after.at("RssAnon") - before.at("RssAnon")) / 1024, file_searched / 1024,
              after.at("VmHWM") / 1024,
              static_cast<long long>(r.matches.empty() ? -1 : r.matches[0].best));
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc == 5 && std::string(argv[1]) == "--search") {
    return Search(argv[2], argv[3], std::atoll(argv[4]));
  }
  const int64_t r = argc > 1 ? std::atoll(argv[1]) : 1000000;
  const int64_t nq = argc > 2 ? std::atoll(argv[2]) : 1000;
  const int64_t d = argc > 3 ? std::atoll(argv[3]) : 256;
  const int64_t centres = argc > 4 ? std::atoll(argv[4]) : 10000;
  const std::string factory = argc > 5 ? argv[5] : "IVF4096,PQ32";
  const std::string nprobe = argc > 6 ? argv[6] : "1";
  const fs::path dir = fs::path(argc > 7 ? argv[7] : "/tmp") /
                       ("database_memory_bench." + std::to_string(::getpid()));
  fs::create_directories(dir);
  const vprfilter::Tensor references = vprfilter::bench::ClusteredReferences(r, d, centres, 1);
  vprfilter::WriteNpy((dir / "queries.npy").string(),
                      vprfilter::bench::NearQueries(references, nq, 2));
  {
    vprfilter::PlaceDatabase db(d);
    db.Add(references);
    db.Save((dir / "exact.vpr").string());
    vprfilter::PlaceIndexOptions build;
    build.factory = factory;
    build.train_size = 50000;
    db.BuildIndex(build);
    db.Save((dir / "index.vpr").string());
  }
  const double exact_mib = static_cast<double>(r) * d * sizeof(float) / (1 << 20);
  std::printf("%lld x %lld references in %lld clusters, %lld queries; exact index %.1f MiB\n",
              static_cast<long long>(r), static_cast<long long>(d), static_cast<long long>(centres),
              static_cast<long long>(nq), exact_mib);
  std::printf(
      "| database | load s | search s | own MiB after load | file MiB after load | own MiB "
      "after search | own %% of exact | file MiB after search | peak RSS MiB |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|\n");
  for (const std::string name : {"exact", "index"}) {
    const std::string command = std::string("'") + argv[0] + "' --search '" +
                                (dir / (name + ".vpr")).string() + "' '" +
                                (dir / "queries.npy").string() + "' " + nprobe;
    FILE* child = ::popen(command.c_str(), "r");
    double v[7] = {0};
    long long best = 0;
    const int got = child ? std::fscanf(child, "%lf %lf %lf %lf %lf %lf %lf %lld", &v[0], &v[1],
                                        &v[2], &v[3], &v[4], &v[5], &v[6], &best)
                          : 0;
    if (child == nullptr || ::pclose(child) != 0 || got != 8) {
      std::fprintf(stderr, "failed: %s\n", command.c_str());
      return 1;
    }
    const std::string label = name == "exact" ? "exact" : factory + " nprobe " + nprobe;
    std::printf("| %s | %.2f | %.2f | %.1f | %.1f | %.1f | %.1f %% | %.1f | %.1f |\n",
                label.c_str(), v[0], v[1], v[2], v[3], v[4], 100 * v[4] / exact_mib, v[5], v[6]);
    std::fflush(stdout);
  }
  fs::remove_all(dir);
  return 0;
}
