// The C++ side of the Python-overhead comparison (bench/python_overhead.py): the seconds of one
// Describer::DescribePixels call on N decoded images, best of R calls, printed as one number.
//
//   describer_call_bench MODEL LAYER IMAGE_DIR N R [THREADS]

#include <fmt/format.h>

#include <algorithm>
#include <limits>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "bench_support.h"
#include "vprfilter/facade/describer.h"
#include "vprfilter/preprocessing/image_folder.h"

int main(int argc, char** argv) {
  if (argc < 6) {
    fmt::print(stderr, "usage: {} MODEL LAYER IMAGE_DIR N R [THREADS]\n", argv[0]);
    return 2;
  }
  using namespace vprfilter;
  DescriberOptions options;
  options.model.model = argv[1];
  options.layer = argv[2];
  options.cache.enabled = false;
  if (argc > 6) options.num_threads = std::stoi(argv[6]);
  const Describer describer(options);
  const std::vector<std::string> paths = ListImages(argv[3]);
  const size_t n = std::min<size_t>(std::stoul(argv[4]), paths.size());
  const int repeats = std::stoi(argv[5]);
  // The same buffer the Python side passes: N x H x W x 3 uint8, BGR.
  const cv::Mat first = cv::imread(paths[0]);
  std::vector<uint8_t> pixels;
  for (size_t i = 0; i < n; ++i) {
    cv::Mat image = cv::imread(paths[i]);
    if (image.size() != first.size()) cv::resize(image, image, first.size());
    pixels.insert(pixels.end(), image.data, image.data + image.total() * 3);
  }
  std::vector<float> out(n * describer.dim());
  double best = std::numeric_limits<double>::infinity();
  for (int r = 0; r < repeats; ++r) {
    const auto start = bench::Clock::now();
    describer.DescribePixels(pixels.data(), static_cast<int64_t>(n), first.rows, first.cols,
                             PixelFormat::kBGR, out.data());
    best = std::min(best, bench::Seconds(start));
  }
  fmt::print("{:.6f}\n", best);
  return 0;
}
