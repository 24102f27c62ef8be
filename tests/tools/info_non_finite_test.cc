// `vprfilter info` reports the layers and blobs whose weights hold NaN or Inf, and how many.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "test_support.h"
#include "vprfilter/importers/caffe_importer.h"

namespace vprfilter {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

TEST(InfoNonFinite, ListsBlobsWithNaNOrInf) {
  testing::TempDir dir;
  const testing::TinyModelFiles files =
      testing::WriteRandomCaffeModel(dir.path(), testing::kTinyPrototxt, 4);
  const std::string info = std::string(VPRFILTER_CLI) + " info " + files.prototxt + " --weights ";
  const testing::CommandResult clean = testing::RunCommand(info + files.weights);
  ASSERT_EQ(clean.exit_code, 0) << clean.output;
  EXPECT_THAT(clean.output, HasSubstr("weights: all finite"));

  NetworkDef def = ImportCaffe(files.prototxt, files.weights);
  auto& weights = def.layers[def.FindLayer("conv1")].blobs[0].values();
  weights[0] = weights[1] = std::nanf("");
  weights[2] = -INFINITY;
  const std::string broken = (dir / "broken.caffemodel").string();
  WriteCaffeModel(def, broken);
  const testing::CommandResult r = testing::RunCommand(info + broken);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("weights: 1 blob(s) with non-finite values (NaN or Inf; "
                                  "calibration refuses this model):\n"
                                  "  layer 'conv1' (Convolution) blob 0 (weights): 2 NaN and 1 "
                                  "infinite of 216 values\n"));
  EXPECT_THAT(r.output, Not(HasSubstr("all finite")));
}

}  // namespace
}  // namespace vprfilter
