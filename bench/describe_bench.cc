// Throughput of the whole describe path (decode, resize, forward, descriptor) against OpenCV dnn
// on the same model, images and batch, measured in the same run, plus the forward pass's GFLOP/s
// against "peak": bare oneDNN fp32 convolutions with the same shapes and batch.
//
//   describe_bench [--images DIR] [--count N] [--batch B] [--repeats R] [--model
//   squeezenet|hybridnet]
//
// Defaults: the first 64 images of Gardens Point day_left from $VPRFILTER_SHARED, batch 16.
// Both sides use linear resizing (what cv::dnn::blobFromImages does) so they do the same work.

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include <dnnl.hpp>
#include <opencv2/core.hpp>
#include <opencv2/dnn.hpp>
#include <opencv2/imgcodecs.hpp>

#include "bench_support.h"
#include "vprfilter/core/paths.h"
#include "vprfilter/descriptors/descriptor.h"
#include "vprfilter/descriptors/image_describer.h"
#include "vprfilter/importers/caffe_importer.h"
#include "vprfilter/network/network.h"
#include "vprfilter/network/random_weights.h"
#include "vprfilter/preprocessing/image_folder.h"

namespace vprfilter {
namespace {

using bench::BareConvolutionSeconds;
using bench::Clock;
using bench::ConvShape;
using bench::Seconds;

struct Case {
  std::string name, prototxt, caffemodel, layer;
  NetworkDef def;
  PreprocessOptions preprocessing;
};

cv::Mat ToBlob(const Tensor& t) {
  std::vector<int> dims(t.shape().begin(), t.shape().end());
  return cv::Mat(static_cast<int>(dims.size()), dims.data(), CV_32F, const_cast<float*>(t.data()));
}

Tensor FromBlob(const cv::Mat& m) {
  Shape shape(m.size.p, m.size.p + m.dims);
  return Tensor(shape, std::vector<float>(m.ptr<float>(), m.ptr<float>() + m.total()));
}

void RunCase(Case& c, const std::vector<std::string>& images, int batch, int repeats) {
  fmt::print("\n== {} to {} | {} images, batch {}, best of {} ==\n", c.name, c.layer, images.size(),
             batch, repeats);
  Network network(c.def);
  DescribeImagesOptions options{c.layer, batch, {}};
  const int64_t n = static_cast<int64_t>(images.size());

  // Ours, whole path.
  DescribeImages(network, c.preprocessing, images, options);  // warm-up, creates the plans
  double ours_path = 1e30;
  for (int r = 0; r < repeats; ++r) {
    const auto t = Clock::now();
    DescribeImages(network, c.preprocessing, images, options);
    ours_path = std::min(ours_path, Seconds(t));
  }
  // Ours, whole path with JPEG decoding at reduced size (PreprocessOptions::fast_decode), and how
  // much its descriptors differ from the full decode's.
  PreprocessOptions fast_preprocessing = c.preprocessing;
  fast_preprocessing.fast_decode = true;
  const Tensor full_descriptors = DescribeImages(network, c.preprocessing, images, options);
  Tensor fast_descriptors = DescribeImages(network, fast_preprocessing, images, options);
  double ours_fast = 1e30;
  for (int r = 0; r < repeats; ++r) {
    const auto t = Clock::now();
    fast_descriptors = DescribeImages(network, fast_preprocessing, images, options);
    ours_fast = std::min(ours_fast, Seconds(t));
  }
  double relative = 0, cosine = 0;
  const int64_t length = full_descriptors.dim(1);
  for (int64_t i = 0; i < n; ++i) {
    const float* a = full_descriptors.data() + i * length;
    const float* b = fast_descriptors.data() + i * length;
    double diff = 0, aa = 0, bb = 0, ab = 0;
    for (int64_t k = 0; k < length; ++k) {
      diff += (double(a[k]) - b[k]) * (double(a[k]) - b[k]);
      aa += double(a[k]) * a[k];
      bb += double(b[k]) * b[k];
      ab += double(a[k]) * b[k];
    }
    relative += std::sqrt(diff / aa) / n;
    cosine += ab / std::sqrt(aa * bb) / n;
  }

  // Ours and OpenCV, forward only, on preloaded batches.
  std::vector<Tensor> batches;
  for (int64_t s = 0; s < n; s += batch) {
    batches.push_back(LoadBatch(
        std::vector<std::string>(images.begin() + s, images.begin() + std::min(n, s + batch)),
        c.preprocessing));
  }
  double ours_forward = 1e30;
  for (int r = 0; r < repeats; ++r) {
    const auto t = Clock::now();
    for (const Tensor& b : batches) network.Forward(b, {c.layer});
    ours_forward = std::min(ours_forward, Seconds(t));
  }

  cv::dnn::Net net = cv::dnn::readNetFromCaffe(c.prototxt, c.caffemodel);
  net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
  const auto& p = c.preprocessing;
  auto opencv_path = [&]() {
    for (int64_t s = 0; s < n; s += batch) {
      std::vector<cv::Mat> decoded;
      for (int64_t i = s; i < std::min(n, s + batch); ++i) decoded.push_back(cv::imread(images[i]));
      net.setInput(cv::dnn::blobFromImages(decoded, p.scale, cv::Size(p.width, p.height),
                                           cv::Scalar(p.mean[0], p.mean[1], p.mean[2]),
                                           /*swapRB=*/false, /*crop=*/false));
      ComputeDescriptors(FromBlob(net.forward(c.layer)));
    }
  };
  opencv_path();  // warm-up
  double cv_path = 1e30, cv_forward = 1e30;
  for (int r = 0; r < repeats; ++r) {
    auto t = Clock::now();
    opencv_path();
    cv_path = std::min(cv_path, Seconds(t));
    t = Clock::now();
    for (const Tensor& b : batches) {
      net.setInput(ToBlob(b));
      net.forward(c.layer);
    }
    cv_forward = std::min(cv_forward, Seconds(t));
  }

  // Peak: bare convolutions with the same shapes, at the same batch.
  const std::vector<ConvShape> convs = bench::Convolutions(c.def, "", c.layer);
  double flops_per_image = 0, bare_seconds = 0;
  for (const ConvShape& conv : convs) {
    flops_per_image += conv.Flops();
    bare_seconds += BareConvolutionSeconds(conv, batch, std::max(repeats, 3));
  }
  const double peak = flops_per_image * batch / bare_seconds / 1e9;
  const double ours_gflops = flops_per_image * n / ours_forward / 1e9;

  fmt::print("{:<34} {:>10} {:>10}\n", "", "img/s", "ratio");
  fmt::print("{:<34} {:>10.1f} {:>10.2f}\n", "vprfilter describe (whole path)", n / ours_path,
             cv_path / ours_path);
  fmt::print("{:<34} {:>10.1f} {:>10.2f}\n", "vprfilter describe, --fast-decode", n / ours_fast,
             cv_path / ours_fast);
  fmt::print("{:<34} {:>10.1f} {:>10}\n", "OpenCV dnn (whole path)", n / cv_path, "1.00");
  fmt::print("{:<34} {:>10.1f} {:>10.2f}\n", "vprfilter forward only", n / ours_forward,
             cv_forward / ours_forward);
  fmt::print("{:<34} {:>10.1f} {:>10}\n", "OpenCV dnn forward only", n / cv_forward, "1.00");
  fmt::print(
      "forward: {:.2f} GFLOP/image over {} convolutions, {:.1f} GFLOP/s; "
      "peak (bare oneDNN convs, batch {}): {:.1f} GFLOP/s; fraction of peak {:.0f} %\n",
      flops_per_image / 1e9, convs.size(), ours_gflops, batch, peak, 100 * ours_gflops / peak);
  fmt::print(
      "whole path at {:.0f} % of the forward-only rate ({:.0f} % with --fast-decode); "
      "--fast-decode descriptors: mean relative L2 difference {:.4f}, mean cosine {:.5f}\n",
      100 * ours_forward / ours_path, 100 * ours_forward / ours_fast, relative, cosine);
}

}  // namespace
}  // namespace vprfilter

int main(int argc, char** argv) {
  using namespace vprfilter;
  const auto shared = SharedDataDir();
  std::string dir = (shared / "data/GardensPointWalking/day_left").string();
  int count = 64, batch = 16, repeats = 3;
  std::string only;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i], value = argv[i + 1];
    if (flag == "--images")
      dir = value;
    else if (flag == "--count")
      count = std::stoi(value);
    else if (flag == "--batch")
      batch = std::stoi(value);
    else if (flag == "--repeats")
      repeats = std::stoi(value);
    else if (flag == "--model")
      only = value;
    else {
      fmt::print(stderr, "unknown flag {}\n", flag);
      return 2;
    }
  }
  try {
    std::vector<std::string> images = ListImages(dir);
    if (static_cast<int>(images.size()) > count) images.resize(count);
    const auto models = shared / "models";
    const auto tmp =
        std::filesystem::temp_directory_path() / "vprfilter_bench_hybridnet.caffemodel";
    std::vector<Case> cases;
    if (only.empty() || only == "squeezenet") {
      Case c{"SqueezeNet v1.0 (Caffe)",
             (models / "squeezenet_v1.0/SqueezeNet_deploy.prototxt").string(),
             (models / "squeezenet_v1.0/squeezenet_v1.0_dc.caffemodel").string(),
             "fire9/concat",
             {},
             {}};
      c.def = ImportCaffe(c.prototxt, c.caffemodel);
      c.preprocessing.mean = {104, 117, 123};
      cases.push_back(std::move(c));
    }
    if (only.empty() || only == "hybridnet") {
      Case c{"HybridNet (random weights)",
             (models / "hybridnet_architecture/HybridNet_deploy.prototxt").string(),
             tmp.string(),
             "relu5",
             {},
             {}};
      c.def = ImportCaffePrototxt(c.prototxt);
      FillRandomWeights(c.def, 1);
      WriteCaffeModel(c.def, c.caffemodel);
      c.preprocessing.mean = {121.5f, 122.4f, 121.3f};
      cases.push_back(std::move(c));
    }
    for (Case& c : cases) {
      c.preprocessing.width = c.preprocessing.height = 227;
      c.preprocessing.resize = ResizeMethod::kLinear;
      c.def.input_shape[0] = batch;
      RunCase(c, images, batch, repeats);
    }
    std::filesystem::remove(tmp);
  } catch (const std::exception& e) {
    fmt::print(stderr, "error: {}\n", e.what());
    return 1;
  }
  return 0;
}
