#pragma once

// A tiny random-weight Caffe model and a folder of random PNG images for the facade tests.

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <string>
#include <vector>

#include "test_support.h"
#include "vprfilter/facade/describer.h"

namespace vprfilter::testing {

struct FacadeFixture {
  TempDir dir;
  TinyModelFiles model;
  std::vector<std::string> images;  // PNG files (lossless), different sizes
  std::vector<cv::Mat> decoded;     // what cv::imread returns for them (BGR)

  explicit FacadeFixture(int count = 7, uint64_t seed = 3) {
    model = WriteRandomCaffeModel(dir.path(), kTinyPrototxt, seed);
    std::filesystem::create_directories(dir / "images");
    cv::RNG rng(seed);
    for (int i = 0; i < count; ++i) {
      cv::Mat image(40 + 3 * i, 50 + 2 * i, CV_8UC3);
      rng.fill(image, cv::RNG::UNIFORM, 0, 256);
      const std::string path = (dir / "images" / ("frame" + std::to_string(i) + ".png")).string();
      cv::imwrite(path, image);
      images.push_back(path);
      decoded.push_back(cv::imread(path, cv::IMREAD_COLOR));
    }
  }

  DescriberOptions Options(const std::string& layer = "relu2") const {
    DescriberOptions o;
    o.model.model = model.prototxt;
    o.model.weights = model.weights;
    o.layer = layer;
    o.batch_size = 3;  // several batches, the last one partial
    o.cache.enabled = false;
    return o;
  }
};

}  // namespace vprfilter::testing
