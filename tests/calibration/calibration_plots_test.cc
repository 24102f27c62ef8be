#include "vprfilter/calibration/calibration_plots.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "test_support.h"
#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

namespace fs = std::filesystem;

// Set VPRFILTER_KEEP_PLOTS=DIR to keep the PNGs for a look.
void Keep(const fs::path& png) {
  if (const char* dir = std::getenv("VPRFILTER_KEEP_PLOTS")) {
    fs::copy_file(png, fs::path(dir) / png.filename(), fs::copy_options::overwrite_existing);
  }
}

// Pixels of roughly this BGR colour.
int CountColour(const cv::Mat& image, cv::Vec3b colour) {
  int n = 0;
  for (int y = 0; y < image.rows; ++y) {
    for (int x = 0; x < image.cols; ++x) {
      const cv::Vec3b p = image.at<cv::Vec3b>(y, x);
      if (std::abs(p[0] - colour[0]) + std::abs(p[1] - colour[1]) + std::abs(p[2] - colour[2]) <
          30) {
        ++n;
      }
    }
  }
  return n;
}

int CountNonWhite(const cv::Mat& image) {
  return image.rows * image.cols - CountColour(image, {255, 255, 255});
}

SetResult SampleSet() {
  SetResult r;
  r.set = {1470, 1470, {1520, 12, 300, 2200, 3100}};
  r.objective_unfiltered = 24.7;
  for (int k = 0; k < 32; ++k) {
    const double x = 4.0 * (k + 1);
    const double positive = 180 - 1.1 * x + 0.004 * x * x;
    const double negative = 205 - 0.9 * x + 0.002 * x * x;
    r.curve.push_back(
        {4 * (k + 1), negative - positive, positive, negative, negative - positive, {}});
  }
  r.best_iteration = 20;
  return r;
}

TEST(CalibrationPlotsTest, SetCurveIsAReadablePng) {
  testing::TempDir dir;
  const fs::path png = dir / "set_curve.png";
  PlotSetCurve(SampleSet(), png.string());
  Keep(png);
  const cv::Mat image = cv::imread(png.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(image.empty());
  EXPECT_EQ(image.cols, 1000);
  EXPECT_EQ(image.rows, 600);
  EXPECT_GT(CountNonWhite(image), 5000);
  EXPECT_GT(CountColour(image, {180, 110, 30}), 500);  // the positive-distance line
  EXPECT_GT(CountColour(image, {40, 40, 215}), 500);   // the negative-distance line
}

TEST(CalibrationPlotsTest, VotesIsAReadablePng) {
  testing::TempDir dir;
  const fs::path png = dir / "votes.png";
  std::vector<int64_t> votes(256);
  for (size_t j = 0; j < votes.size(); ++j) votes[j] = static_cast<int64_t>((j * 37) % 51);
  PlotVotes(votes, 50, 0.66, png.string());
  Keep(png);
  const cv::Mat image = cv::imread(png.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(image.empty());
  EXPECT_EQ(image.cols, 1200);
  EXPECT_EQ(image.rows, 600);
  EXPECT_GT(CountColour(image, {40, 40, 215}), 2000);   // removed channels' bars
  EXPECT_GT(CountColour(image, {180, 110, 30}), 2000);  // kept channels' bars
  EXPECT_GT(CountColour(image, {0, 140, 255}), 1000);   // the threshold line
}

TEST(CalibrationPlotsTest, DegenerateInputStillPlotsOrFailsClearly) {
  testing::TempDir dir;
  SetResult flat;
  flat.curve = {{4, 0, 1, 1, 0, {}}};
  PlotSetCurve(flat, (dir / "flat.png").string());  // one point, zero range
  EXPECT_TRUE(fs::exists(dir / "flat.png"));
  PlotVotes({0, 0, 0}, 1, 0.5, (dir / "zero.png").string());
  EXPECT_TRUE(fs::exists(dir / "zero.png"));
  EXPECT_THROW(PlotSetCurve(SetResult{}, (dir / "empty.png").string()), Error);
  EXPECT_THROW(PlotSetCurve(SampleSet(), (dir / "curve.jpg").string()), Error);
  EXPECT_THROW(PlotVotes({}, 5, 0.66, (dir / "v.png").string()), Error);
  EXPECT_THROW(PlotVotes({1}, 0, 0.66, (dir / "v.png").string()), Error);
  EXPECT_THROW(PlotSetCurve(SampleSet(), (dir / "missing_dir" / "c.png").string()), Error);
}

}  // namespace
}  // namespace vprfilter
