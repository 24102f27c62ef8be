// The C++ side of the Python-overhead comparison (bench/python_overhead.py): the seconds of one
// Describer::DescribePixels call on N decoded images, best of R calls, printed as one number.
//
//   describer_call_bench MODEL LAYER IMAGE_DIR N R [THREADS [OUT_NPY [files]]]
//
// OUT_NPY (not "-"): the N x D float32 descriptors of the last call, written as a .npy file (so
// that the Python side can compare them bitwise). "files": time Describer::DescribeFiles on the
// first N paths instead (decoding included, descriptor cache off).

#include <fmt/format.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "bench_support.h"
#include "vprfilter/facade/describer.h"
#include "vprfilter/preprocessing/image_folder.h"

namespace {

// A 2-D little-endian float32 .npy file (format version 1.0).
bool WriteNpy(const std::string& path, const float* data, size_t rows, size_t cols) {
  std::string header =
      fmt::format("{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, {}), }}", rows, cols);
  const size_t unpadded = 10 + header.size() + 1;
  header.append((64 - unpadded % 64) % 64, ' ');
  header.push_back('\n');
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) return false;
  const uint16_t length = static_cast<uint16_t>(header.size());
  const unsigned char prefix[8] = {0x93, 'N', 'U', 'M', 'P', 'Y', 1, 0};
  bool ok = std::fwrite(prefix, 1, 8, f) == 8;
  const unsigned char len[2] = {static_cast<unsigned char>(length & 0xff),
                                static_cast<unsigned char>(length >> 8)};
  ok = ok && std::fwrite(len, 1, 2, f) == 2;
  ok = ok && std::fwrite(header.data(), 1, header.size(), f) == header.size();
  ok = ok && std::fwrite(data, sizeof(float), rows * cols, f) == rows * cols;
  return std::fclose(f) == 0 && ok;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 6) {
    fmt::print(stderr, "usage: {} MODEL LAYER IMAGE_DIR N R [THREADS [OUT_NPY [files]]]\n",
               argv[0]);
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
  const std::string npy = argc > 7 ? argv[7] : "-";
  const bool files = argc > 8 && std::string(argv[8]) == "files";
  std::vector<float> out(n * describer.dim());
  double best = std::numeric_limits<double>::infinity();
  if (files) {
    const std::vector<std::string> first_n(paths.begin(), paths.begin() + n);
    for (int r = 0; r < repeats; ++r) {
      const auto start = bench::Clock::now();
      const Tensor descriptors = describer.DescribeFiles(first_n);
      best = std::min(best, bench::Seconds(start));
      std::copy(descriptors.data(), descriptors.data() + out.size(), out.begin());
    }
    if (npy != "-" && !WriteNpy(npy, out.data(), n, describer.dim())) {
      fmt::print(stderr, "cannot write {}\n", npy);
      return 1;
    }
    fmt::print("{:.6f}\n", best);
    return 0;
  }
  // The same buffer the Python side passes: N x H x W x 3 uint8, BGR.
  const cv::Mat first = cv::imread(paths[0]);
  std::vector<uint8_t> pixels;
  for (size_t i = 0; i < n; ++i) {
    cv::Mat image = cv::imread(paths[i]);
    if (image.size() != first.size()) cv::resize(image, image, first.size());
    pixels.insert(pixels.end(), image.data, image.data + image.total() * 3);
  }
  for (int r = 0; r < repeats; ++r) {
    const auto start = bench::Clock::now();
    describer.DescribePixels(pixels.data(), static_cast<int64_t>(n), first.rows, first.cols,
                             PixelFormat::kBGR, out.data());
    best = std::min(best, bench::Seconds(start));
  }
  if (npy != "-" && !WriteNpy(npy, out.data(), n, describer.dim())) {
    fmt::print(stderr, "cannot write {}\n", npy);
    return 1;
  }
  fmt::print("{:.6f}\n", best);
  return 0;
}
