// What the exact search costs where the linear first-layer update does not apply (a ViT's token
// blocks, a ResNet's residual blocks: strategy tail, F -> E recomputed per candidate) against where
// it does (strategy incremental), with the naive reference (the whole network per candidate) and
// the gradient-screened search (--screen maps evaluated exactly per iteration) in the same run.
// Random weights (the networks of tests/network/transformer_test_nets.h at bench
// sizes), random images, one calibration set of 7 images, batch size 4.
//
//   token_calibration_bench [--vit-image 224] [--patch 14] [--vit-channels 64]
//                           [--resnet-image 56] [--resnet-channels 64] [--cap 0.5]
//                           [--candidates 32] [--naive 1] [--screen 16]

#include <fmt/format.h>
#include <omp.h>

#include <algorithm>
#include <string>
#include <vector>

#include "bench_util.h"
#include "transformer_test_nets.h"
#include "vprfilter/calibration/filter_search.h"
#include "vprfilter/network/network.h"

namespace vprfilter {
namespace {

using bench::Clock;
using bench::Seconds;

struct Options {
  testing::VitSizes vit{224, 14, 1, 64, 256};
  int64_t resnet_image = 56, resnet_channels = 64;
  double cap = 0.5;
  int64_t per_pass = 32;
  bool naive = true;
  int64_t screen = 16;  // 0: no screened search
};

Tensor RandomImages(int64_t size, uint32_t seed) {
  testing::TokenNetBuilder b(seed);
  return b.Random({7, 3, size, size}, 1.0f);
}

void RunCase(const std::string& what, Network& network, const TokenLayout& tokens,
             const std::string& filter, const std::string& extract, const Tensor& images,
             const Options& o) {
  FilterSearchOptions options;
  options.filter_layer = filter;
  options.extract_layer = extract;
  options.cap = o.cap;
  options.candidates_per_pass = o.per_pass;
  options.token_layout = tokens;
  std::string warning;
  options.warning = [&](const std::string& m) { warning = m; };
  FilterSearch search(network, options);
  const int64_t channels = search.channels(), iterations = search.iterations();
  int64_t evaluations = 1;  // J({})
  for (int64_t k = 0; k < iterations; ++k) evaluations += channels - 4 * k + 1;
  const CalibrationSet set{0, 1, {2, 3, 4, 5, 6}};
  search.Run(images, set);  // warm-up: the plans
  const auto t = Clock::now();
  const SetResult fast = search.Run(images, set);
  const double seconds = Seconds(t);
  fmt::print("{:<44} {:>11} {:>4} {:>6} {:>8.3f} s {:>8.3f} ms", what,
             SearchStrategyName(search.strategy()), channels, evaluations, seconds,
             1e3 * seconds / evaluations);
  if (o.naive) {
    NaiveFilterSearch(network, options, images, set);  // warm-up
    const auto tn = Clock::now();
    const SetResult naive = NaiveFilterSearch(network, options, images, set);
    const double naive_seconds = Seconds(tn);
    fmt::print(" {:>8.3f} s {:>6.1f}x {}", naive_seconds, naive_seconds / seconds,
               naive.selected_channels == fast.selected_channels ? "same" : "DIFFERENT");
  }
  if (o.screen > 0) {
    options.search = SearchMode::kScreened;
    options.screen = o.screen;
    FilterSearch screened_search(network, options);
    screened_search.Run(images, set);  // warm-up
    const auto ts = Clock::now();
    const SetResult screened = screened_search.Run(images, set);
    const double screened_seconds = Seconds(ts);
    std::vector<int64_t> a = fast.selected_channels, b = screened.selected_channels, common;
    std::sort(a.begin(), a.end());
    std::sort(b.begin(), b.end());
    std::set_intersection(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(common));
    fmt::print(" {:>8.3f} s {:>6.1f}x {}/{} J {:.4f}/{:.4f}", screened_seconds,
               seconds / screened_seconds, common.size(), a.size(),
               screened.curve[screened.best_iteration].objective,
               fast.curve[fast.best_iteration].objective);
  }
  fmt::print("\n");
  if (!warning.empty()) fmt::print("    warning: {}\n", warning);
}

void Run(const Options& o) {
  fmt::print(
      "{} threads, load average {:.2f}; one set of 7 images, b = 4, cap {}, {} candidates "
      "per pass\n",
      omp_get_max_threads(), bench::LoadAverage(), o.cap, o.per_pass);
  fmt::print("{:<44} {:>11} {:>4} {:>6} {:>10} {:>11}", "case", "strategy", "C", "evals", "exact",
             "per cand.");
  if (o.naive) fmt::print(" {:>10} {:>7}", "naive", "speed-up");
  if (o.screen > 0) {
    fmt::print(" {:>10} {:>7} {}", fmt::format("screen {}", o.screen), "speed-up",
               "same maps, best J screened/exact");
  }
  fmt::print("\n");
  const testing::VitSizes& v = o.vit;
  Network vit(testing::TinyVit(1, v));
  const Tensor vit_images = RandomImages(v.image, 2);
  const std::string vit_name =
      fmt::format("ViT {}px/{} C={} T={}", v.image, v.patch, v.channels, v.tokens());
  RunCase(vit_name + " block1 -> block2", vit, testing::TinyVitLayout(v), "block1", "block2",
          vit_images, o);
  RunCase(vit_name + " embed -> cls", vit, testing::TinyVitLayout(v), "embed", "cls", vit_images,
          o);
  Network resnet(testing::TinyResNet(1, o.resnet_channels, o.resnet_image));
  const Tensor resnet_images = RandomImages(o.resnet_image, 3);
  const std::string resnet_name =
      fmt::format("ResNet {}px C={}", o.resnet_image, o.resnet_channels);
  RunCase(resnet_name + " stem2 -> head (residual)", resnet, {}, "stem2", "head", resnet_images, o);
  RunCase(resnet_name + " stem -> head", resnet, {}, "stem", "head", resnet_images, o);
}

}  // namespace
}  // namespace vprfilter

int main(int argc, char** argv) {
  vprfilter::Options o;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i], value = argv[i + 1];
    if (flag == "--vit-image")
      o.vit.image = std::stoll(value);
    else if (flag == "--patch")
      o.vit.patch = std::stoll(value);
    else if (flag == "--vit-channels") {
      o.vit.channels = std::stoll(value);
      o.vit.hidden = 4 * o.vit.channels;
    } else if (flag == "--resnet-image")
      o.resnet_image = std::stoll(value);
    else if (flag == "--resnet-channels")
      o.resnet_channels = std::stoll(value);
    else if (flag == "--cap")
      o.cap = std::stod(value);
    else if (flag == "--candidates")
      o.per_pass = std::stoll(value);
    else if (flag == "--naive")
      o.naive = value != "0";
    else if (flag == "--screen")
      o.screen = std::stoll(value);
    else {
      fmt::print(stderr, "unknown flag {}\n", flag);
      return 2;
    }
  }
  try {
    vprfilter::Run(o);
  } catch (const std::exception& e) {
    fmt::print(stderr, "error: {}\n", e.what());
    return 1;
  }
  return 0;
}
