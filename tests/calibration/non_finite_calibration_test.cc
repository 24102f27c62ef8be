// Calibration refuses a network with NaN or Inf weights up to the extraction layer (every
// objective would be NaN), naming the layer and the blob.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "test_support.h"
#include "vprfilter/calibration/filter_search.h"
#include "vprfilter/core/error.h"
#include "vprfilter/importers/caffe_importer.h"
#include "vprfilter/network/network.h"

namespace vprfilter {
namespace {

using testing::ErrorMessageOf;
using ::testing::HasSubstr;

NetworkDef TinyDef(const testing::TempDir& dir) {
  const testing::TinyModelFiles files =
      testing::WriteRandomCaffeModel(dir.path(), testing::kTinyPrototxt, 5);
  return ImportCaffe(files.prototxt, files.weights);
}

FilterSearchOptions Options(const std::string& filter, const std::string& extract) {
  FilterSearchOptions options;
  options.filter_layer = filter;
  options.extract_layer = extract;
  return options;
}

TEST(NonFiniteCalibration, FilterSearchRefusesNaNWeightsNamingLayerAndBlob) {
  testing::TempDir dir;
  NetworkDef def = TinyDef(dir);
  def.layers[def.FindLayer("conv2")].blobs[0].values()[3] = std::nanf("");
  def.layers[def.FindLayer("conv2")].blobs[1].values()[0] = INFINITY;
  Network network(std::move(def));
  const std::string message =
      ErrorMessageOf([&] { FilterSearch search(network, Options("relu1", "relu2")); });
  EXPECT_EQ(message,
            "cannot calibrate: caffe model 'tiny' layer 'conv2' (Convolution) blob 0 (weights): "
            "1 NaN and 0 infinite of 432 values (and 1 more blob); non-finite weights up to "
            "FilterSearchOptions::extract_layer 'relu2' would make every objective NaN");
  // The naive reference search takes the same path.
  EXPECT_THAT(ErrorMessageOf([&] {
                NaiveFilterSearch(network, Options("relu1", "relu2"), Tensor({3, 3, 32, 32}),
                                  CalibrationSet{0, 1, {2}});
              }),
              HasSubstr("layer 'conv2' (Convolution) blob 0 (weights)"));
}

TEST(NonFiniteCalibration, LayersAfterTheExtractionLayerDoNotMatter) {
  testing::TempDir dir;
  NetworkDef def = TinyDef(dir);
  def.layers[def.FindLayer("conv2")].blobs[0].values()[0] = std::nanf("");
  Network network(std::move(def));
  EXPECT_EQ(ErrorMessageOf([&] { FilterSearch search(network, Options("conv1", "relu1")); }), "");
}

}  // namespace
}  // namespace vprfilter
