// Online localisation at batch 1 (issue 8): SqueezeNet v1.0 to fire9/concat with a filter at
// fire3/concat, a database of 10,000 references, frames already decoded. Prints latency p50/p95,
// frames/s, and where the time goes (preprocessing, forward + descriptor, search).
//
//   localize_bench [--references N] [--frames F] [--threads T] [--filter FILE.json]
//
// The references are random unit vectors (the search costs the same for any values); the frames
// are the first F Gardens Point night_right images from $VPRFILTER_SHARED. Without --filter, a
// filter removing every fifth fire3/concat map is used (the forward pass costs the same as with a
// calibrated one).

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "bench_support.h"
#include "vprfilter/core/paths.h"
#include "vprfilter/facade/localizer.h"
#include "vprfilter/preprocessing/image_folder.h"
#include "vprfilter/preprocessing/preprocessing.h"

namespace vprfilter {
namespace {

using bench::Clock;
using bench::Seconds;

double Percentile(std::vector<double> v, double p) {
  std::sort(v.begin(), v.end());
  const size_t i = static_cast<size_t>(std::ceil(p / 100.0 * v.size())) - 1;
  return v[std::min(i, v.size() - 1)];
}

int Run(int argc, char** argv) {
  int64_t references = 10000, frames = 50;
  int threads = 0;
  std::string filter_path;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--references")
      references = std::stoll(argv[i + 1]);
    else if (flag == "--frames")
      frames = std::stoll(argv[i + 1]);
    else if (flag == "--threads")
      threads = std::stoi(argv[i + 1]);
    else if (flag == "--filter")
      filter_path = argv[i + 1];
    else {
      fmt::print(stderr, "unknown flag {}\n", flag);
      return 2;
    }
  }
  const auto shared = SharedDataDir();
  const auto night = shared / "data/GardensPointWalking/night_right";
  const std::string card = std::string(VPRFILTER_SOURCE_DIR) + "/models/squeezenet_v1.0_caffe.json";
  if (!std::filesystem::exists(night) ||
      !std::filesystem::exists(shared / "models/squeezenet_v1.0")) {
    fmt::print("shared data not found under {}: benchmark skipped\n", shared.string());
    return 0;
  }
  DescriberOptions options;
  options.model.model = card;
  options.layer = "fire9/concat";
  options.num_threads = threads;
  options.cache.enabled = false;
  if (!filter_path.empty()) {
    options.filter_path = filter_path;
  } else {
    FeatureMapFilter filter;
    filter.filter_layer = "fire3/concat";
    for (int64_t c = 0; c < 128; c += 5) filter.removed_channels.push_back(c);
    options.filter = filter;
  }
  auto describer = std::make_shared<const Describer>(options);
  const int64_t d = describer->dim();

  auto database = std::make_shared<PlaceDatabase>(d, describer->identity());
  {
    std::mt19937_64 rng(1);
    std::normal_distribution<float> normal;
    std::vector<float> rows(references * d);
    for (int64_t r = 0; r < references; ++r) {
      double norm = 0;
      for (int64_t k = 0; k < d; ++k) norm += std::pow(rows[r * d + k] = normal(rng), 2);
      for (int64_t k = 0; k < d; ++k) rows[r * d + k] /= static_cast<float>(std::sqrt(norm));
    }
    database->Add(rows.data(), references);
  }
  const std::vector<std::string> paths = ListImages(night.string());
  std::vector<cv::Mat> decoded;
  for (int64_t i = 0; i < frames && i < static_cast<int64_t>(paths.size()); ++i) {
    decoded.push_back(cv::imread(paths[i]));
  }
  const Localizer localizer(describer, database);

  fmt::print(
      "localize_bench: SqueezeNet v1.0 fire9/concat (D = {}), filter {}, {} references, "
      "{} decoded {}x{} frames, batch 1, threads {}\n",
      d, filter_path.empty() ? "every 5th fire3/concat map" : filter_path, references,
      decoded.size(), decoded[0].cols, decoded[0].rows,
      threads == 0 ? "all" : std::to_string(threads));
  for (int i = 0; i < 3; ++i) localizer.Localize(decoded[i % decoded.size()]);  // warm-up (plans)

  std::vector<double> total, preprocess, describe, search;
  const PreprocessOptions& p = describer->preprocessing();
  std::vector<float> pixels(3 * p.width * p.height);
  for (int pass = 0; pass < 3; ++pass) {
    for (const cv::Mat& frame : decoded) {
      auto t = Clock::now();
      const Localization l = localizer.Localize(frame);
      total.push_back(Seconds(t));
      // The phases, measured separately on the same frame.
      t = Clock::now();
      PreprocessImage(frame, p, pixels.data());
      preprocess.push_back(Seconds(t));
      t = Clock::now();
      const Tensor q = describer->DescribeImages({frame});
      describe.push_back(Seconds(t));
      t = Clock::now();
      PlaceSearchOptions so;
      const PlaceSearchResult r = database->Search(q.data(), 1, so);
      search.push_back(Seconds(t));
      if (r.indices[0] != l.best) fmt::print(stderr, "inconsistent best match\n");
    }
  }
  const double p50 = Percentile(total, 50), p95 = Percentile(total, 95);
  fmt::print(
      "latency per frame: p50 {:.2f} ms, p95 {:.2f} ms -> {:.1f} frames/s at p50 ({} frames)\n",
      p50 * 1e3, p95 * 1e3, 1.0 / p50, total.size());
  const double pre = Percentile(preprocess, 50), desc = Percentile(describe, 50),
               srch = Percentile(search, 50);
  fmt::print(
      "phases (p50): preprocess (crop/resize/normalise) {:.2f} ms | forward + descriptor "
      "{:.2f} ms | search over {} references {:.2f} ms\n",
      pre * 1e3, (desc - pre) * 1e3, references, srch * 1e3);
  return 0;
}

}  // namespace
}  // namespace vprfilter

int main(int argc, char** argv) { return vprfilter::Run(argc, argv); }
