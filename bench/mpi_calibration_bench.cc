// MPI calibration on this machine: 1 rank x 2 threads against 2 ranks x 1 thread, on 4 HybridNet
// sets (architecture prototxt, random weights, relu2 -> relu5, Gardens Point night_right against
// day_left, queries 20:40:140, hard offset 10, 4 random negatives, batch size 4, cap 0.5), both
// through the `vprfilter calibrate` binary. Prints sets per minute, the parallel efficiency, and
// the K-machine model T(K) = ceil(S/K) x per-set time + fixed (startup, loading) + gather, checked
// against the measured 2-rank point. Also checks that both filters are identical (timings aside).
//
//   mpi_calibration_bench [--cap 0.5] [--keep DIR]
//
// --cap below 0.5 shortens every set (fewer greedy iterations) on a busy machine.

#include <fmt/format.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "bench_util.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/json_file.h"
#include "vprfilter/core/paths.h"
#include "vprfilter/importers/caffe_importer.h"
#include "vprfilter/network/random_weights.h"

namespace vprfilter {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct RunTimes {
  double wall = 0;                  // the whole process (or mpirun job)
  double calibration = 0;           // RunCalibration's total_seconds
  std::vector<double> set_seconds;  // each set's search, as the rank that ran it measured it
  json filter;
};

RunTimes Calibrate(const std::string& launcher, const std::string& args, const std::string& out) {
  const auto start = std::chrono::steady_clock::now();
  const std::string command = launcher + VPRFILTER_CLI + " " + args + " --out " + out;
  if (std::system(command.c_str()) != 0) throw Error("failed: " + command);
  RunTimes t;
  t.wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  t.filter = ReadJsonObject(out, "filter");
  t.calibration = t.filter["timings"]["total_seconds"].get<double>();
  for (const json& s : t.filter["sets"]) t.set_seconds.push_back(s["seconds"].get<double>());
  return t;
}

json WithoutTimings(json doc) {
  doc.erase("timings");
  for (auto& set : doc["sets"]) set.erase("seconds");
  return doc;
}

double Mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return s / static_cast<double>(v.size());
}

void Run(const std::string& keep, double cap) {
  const fs::path shared = SharedDataDir();
  const fs::path prototxt = shared / "models/hybridnet_architecture/HybridNet_deploy.prototxt";
  const fs::path gp = shared / "data/GardensPointWalking";
  if (!fs::exists(prototxt) || !fs::exists(gp / "night_right")) {
    fmt::print("shared data (HybridNet prototxt, Gardens Point) not found: skipped\n");
    return;
  }
  const fs::path dir =
      keep.empty() ? fs::temp_directory_path() / "vprfilter_mpi_bench" : fs::path(keep);
  fs::create_directories(dir);
  NetworkDef def = ImportCaffePrototxt(prototxt.string());
  FillRandomWeights(def, 1);
  const std::string weights = (dir / "hybridnet_random.caffemodel").string();
  WriteCaffeModel(def, weights);
  const std::string args = fmt::format(
      "calibrate --model {} --weights {} --mean 121.5,122.4,121.3 --filter-layer relu2 "
      "--extract-layer relu5 --query {} --reference {} --calib 20:40:140 --hard-offset 10 "
      "--negatives 4 --batch-size 4 --cap {} --quiet",
      prototxt.string(), weights, (gp / "night_right").string(), (gp / "day_left").string(), cap);
  for (const char* f : {"one.json", "two.json"}) fs::remove(dir / f);

  const double load_before = vprfilter::bench::LoadAverage();
  const RunTimes one =
      Calibrate("OMP_WAIT_POLICY=passive ", args + " --threads 2", (dir / "one.json").string());
  const RunTimes two = Calibrate(
      "OMP_WAIT_POLICY=passive mpirun --allow-run-as-root --oversubscribe -x OMP_WAIT_POLICY "
      "-n 2 ",
      args + " --threads 1", (dir / "two.json").string());
  const double load_after = vprfilter::bench::LoadAverage();
  const size_t sets = one.set_seconds.size();
  const bool identical = WithoutTimings(one.filter) == WithoutTimings(two.filter);

  fmt::print(
      "\n== MPI calibration: {} HybridNet sets (random weights), relu2 -> relu5, cap {} ==\n", sets,
      cap);
  fmt::print("load average (1 min) before {:.2f}, after {:.2f}; {} cores\n", load_before,
             load_after, std::thread::hardware_concurrency());
  fmt::print("filters identical apart from timings: {}\n\n", identical ? "yes" : "NO");
  fmt::print(
      "| run | wall s | calibration s | mean s per set | sets per minute "
      "|\n|---|---|---|---|---|\n");
  for (const auto& [name, t] : {std::pair<const char*, const RunTimes&>{"1 rank x 2 threads", one},
                                {"2 ranks x 1 thread", two}}) {
    fmt::print("| {} | {:.1f} | {:.1f} | {:.1f} | {:.2f} |\n", name, t.wall, t.calibration,
               Mean(t.set_seconds), 60.0 * static_cast<double>(sets) / t.wall);
  }
  // Efficiency of 2 ranks against 1 rank with the same 2 cores.
  fmt::print(
      "\n2 ranks x 1 thread vs 1 rank x 2 threads: speed-up {:.2f} (wall), {:.2f} "
      "(calibration)\n",
      one.wall / two.wall, one.calibration / two.calibration);
  // The model: rounds of K sets, each as long as its slowest set, plus what is not the searches
  // (process start, model and image loading, identity hashing: fixed) and the gathers.
  double rounds = 0;
  for (size_t i = 0; i < sets; i += 2) {
    rounds += std::max(two.set_seconds[i], i + 1 < sets ? two.set_seconds[i + 1] : 0.0);
  }
  const double fixed_one = one.wall - [&] {
    double s = 0;
    for (double x : one.set_seconds) s += x;
    return s;
  }();
  const double predicted_two = std::ceil(sets / 2.0) * Mean(two.set_seconds) + fixed_one;
  fmt::print(
      "model, 2 ranks: ceil({}/2) x {:.1f} s per set (1 thread) + {:.1f} s fixed (from the "
      "1-rank run) = {:.1f} s predicted, {:.1f} s measured ({:+.1f} %); rounds of the "
      "slowest set {:.1f} s, so gathers and waiting cost {:.1f} s\n",
      sets, Mean(two.set_seconds), fixed_one, predicted_two, two.wall,
      100.0 * (two.wall - predicted_two) / predicted_two, rounds, two.wall - rounds - fixed_one);
  fmt::print("\nK machines like this one (1 rank x 2 threads each), S = 50 sets (the paper's):\n");
  for (int k : {1, 2, 5, 10, 25, 50}) {
    const double t = std::ceil(50.0 / k) * Mean(one.set_seconds) + fixed_one;
    fmt::print("  K = {:>2}: {:>7.0f} s, {:.2f} sets per minute\n", k, t, 60.0 * 50 / t);
  }
}

}  // namespace
}  // namespace vprfilter

int main(int argc, char** argv) {
  std::string keep;
  double cap = 0.5;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (std::string(argv[i]) == "--keep") keep = argv[i + 1];
    if (std::string(argv[i]) == "--cap") cap = std::stod(argv[i + 1]);
  }
  try {
    vprfilter::Run(keep, cap);
  } catch (const std::exception& e) {
    fmt::print(stderr, "error: {}\n", e.what());
    return 1;
  }
  return 0;
}
