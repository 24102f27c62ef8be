#include "vprfilter/descriptors/descriptor.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <limits>
#include <random>

#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

using ::testing::ElementsAre;

// Straightforward reference: the method.md's regions written out with explicit bounds.
std::vector<float> ReferenceDescriptor(const float* maps, int64_t c, int64_t h, int64_t w) {
  const int64_t h2 = (h + 1) / 2, w2 = (w + 1) / 2;
  const int64_t bounds[5][4] = {
      {0, h, 0, w}, {0, h2, 0, w2}, {0, h2, w2 - 1, w}, {h2 - 1, h, 0, w2}, {h2 - 1, h, w2 - 1, w}};
  std::vector<float> d;
  for (int64_t ch = 0; ch < c; ++ch) {
    for (const auto& b : bounds) {
      float m = -std::numeric_limits<float>::infinity();
      for (int64_t r = b[0]; r < b[1]; ++r)
        for (int64_t col = b[2]; col < b[3]; ++col) m = std::max(m, maps[(ch * h + r) * w + col]);
      d.push_back(m);
    }
  }
  return d;
}

TEST(DescriptorLength, ConvAndVectorShapes) {
  EXPECT_EQ(DescriptorLength({1, 256, 13, 13}), 1280);
  EXPECT_EQ(DescriptorLength({7, 3, 2, 5}), 15);
  EXPECT_EQ(DescriptorLength({1, 4096}), 4096);
  EXPECT_EQ(DescriptorLength({2, 1000, 1, 1}), 1000);
  EXPECT_EQ(DescriptorLength({0, 8, 4, 4}), 40);
  // H x 1 (not 1 x 1) is still a map: five regions.
  EXPECT_EQ(DescriptorLength({1, 8, 3, 1}), 40);
  EXPECT_THROW(DescriptorLength({1, 256, 13}), Error);
  EXPECT_THROW(DescriptorLength({256}), Error);
  EXPECT_THROW(DescriptorLength({1, 0, 13, 13}), Error);
  EXPECT_THROW(DescriptorLength({1, 4, 0, 13}), Error);
}

TEST(ComputeDescriptors, HandComputed13x13) {
  // One channel; put distinct peaks where only some regions see them.
  Tensor t({1, 1, 13, 13}, 0.0f);
  auto at = [&](int r, int c) -> float& { return t.data()[r * 13 + c]; };
  at(0, 0) = 1;    // TL only
  at(0, 12) = 2;   // TR only
  at(12, 0) = 3;   // BL only
  at(12, 12) = 4;  // BR only
  EXPECT_THAT(ComputeDescriptors(t).values(), ElementsAre(4, 1, 2, 3, 4));
  // Row 6 / column 6 belong to both halves (rows 0..6 and 6..12).
  at(6, 6) = 9;  // the centre: in all four quadrants
  EXPECT_THAT(ComputeDescriptors(t).values(), ElementsAre(9, 9, 9, 9, 9));
  at(6, 6) = 0;
  at(6, 2) = 8;  // middle row, left: TL and BL
  EXPECT_THAT(ComputeDescriptors(t).values(), ElementsAre(8, 8, 2, 8, 4));
  at(5, 7) = 7;  // row 5 is top only; col 7 is right only: TR
  EXPECT_THAT(ComputeDescriptors(t).values(), ElementsAre(8, 8, 7, 8, 4));
}

TEST(ComputeDescriptors, LopsidedEvenSplit4x4) {
  // H = W = 4: h2 = w2 = 2; top rows 0..1, bottom rows 1..3; left cols 0..1, right cols 1..3.
  // Values r*4 + c, so each region's maximum is at its bottom-right corner.
  std::vector<float> v(16);
  for (int i = 0; i < 16; ++i) v[i] = static_cast<float>(i);
  const Tensor t({1, 1, 4, 4}, v);
  // whole 15; TL (1,1)=5; TR (1,3)=7; BL (3,1)=13; BR (3,3)=15.
  EXPECT_THAT(ComputeDescriptors(t).values(), ElementsAre(15, 5, 7, 13, 15));
  // Reversed values: maxima at the top-left corners: TL (0,0)=15, TR (0,1)=14, BL (1,0)=11,
  // BR (1,1)=10.
  for (int i = 0; i < 16; ++i) v[i] = static_cast<float>(15 - i);
  EXPECT_THAT(ComputeDescriptors(Tensor({1, 1, 4, 4}, v)).values(),
              ElementsAre(15, 15, 14, 11, 10));
}

TEST(ComputeDescriptors, OddSmallAndDegenerateMaps) {
  // 3 x 3: h2 = w2 = 2: rows 0..1 and 1..2, both halves share the middle.
  std::vector<float> v = {1, 2, 3,  //
                          4, 5, 6,  //
                          7, 8, 9};
  EXPECT_THAT(ComputeDescriptors(Tensor({1, 1, 3, 3}, v)).values(), ElementsAre(9, 5, 6, 8, 9));
  // 1 x 2 map (not 1 x 1): h2 = 1, w2 = 1; rows [0,1) for both halves, cols [0,1) and [0,2).
  EXPECT_THAT(ComputeDescriptors(Tensor({1, 1, 1, 2}, {5, 3})).values(),
              ElementsAre(5, 5, 5, 5, 5));
  EXPECT_THAT(ComputeDescriptors(Tensor({1, 1, 1, 2}, {3, 5})).values(),
              ElementsAre(5, 3, 5, 3, 5));
  // 2 x 1: top row 0 only, bottom rows 0..1.
  EXPECT_THAT(ComputeDescriptors(Tensor({1, 1, 2, 1}, {1, 2})).values(),
              ElementsAre(2, 1, 1, 2, 2));
  // Negative activations (e.g. a linear layer) are kept; no clamping at 0.
  EXPECT_THAT(ComputeDescriptors(Tensor({1, 1, 2, 2}, {-4, -3, -2, -1})).values(),
              ElementsAre(-1, -4, -3, -2, -1));
}

TEST(ComputeDescriptors, ChannelMajorLayoutAndBatch) {
  // 2 images x 3 channels x 5 x 7 random maps against the reference.
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> uniform(-1, 1);
  Tensor t({2, 3, 5, 7});
  for (auto& x : t.values()) x = uniform(rng);
  const Tensor d = ComputeDescriptors(t);
  ASSERT_THAT(d.shape(), ElementsAre(2, 15));
  for (int i = 0; i < 2; ++i) {
    const auto expected = ReferenceDescriptor(t.data() + i * 3 * 35, 3, 5, 7);
    EXPECT_TRUE(std::equal(expected.begin(), expected.end(), d.data() + i * 15)) << i;
  }
  // Into a caller buffer: same values.
  std::vector<float> buffer(30, -99);
  ComputeDescriptorsInto(t, buffer.data());
  EXPECT_EQ(buffer, d.values());
}

TEST(ComputeDescriptors, RandomRelu5SizedMapsMatchReference) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> uniform(0, 10);
  Tensor t({1, 256, 13, 13});
  for (auto& x : t.values()) x = uniform(rng);
  const Tensor d = ComputeDescriptors(t);
  EXPECT_EQ(d.values(), ReferenceDescriptor(t.data(), 256, 13, 13));
}

TEST(ComputeDescriptors, FullyConnectedIsTheRawVector) {
  const Tensor fc({2, 3}, {1, -2, 3, 4, 5, 6});
  const Tensor d = ComputeDescriptors(fc);
  EXPECT_THAT(d.shape(), ElementsAre(2, 3));
  EXPECT_EQ(d.values(), fc.values());
  const Tensor one_by_one({2, 3, 1, 1}, {1, -2, 3, 4, 5, 6});
  const Tensor d1 = ComputeDescriptors(one_by_one);
  EXPECT_THAT(d1.shape(), ElementsAre(2, 3));
  EXPECT_EQ(d1.values(), fc.values());
}

TEST(ComputeDescriptors, EmptyBatch) {
  EXPECT_THAT(ComputeDescriptors(Tensor({0, 4, 3, 3})).shape(), ElementsAre(0, 20));
}

TEST(DescriptorGradient, EachRegionsGradientGoesToItsMaximum) {
  // 3 x 3: the centre is in every quadrant; the maximum 9 at the centre takes all five.
  const Tensor map({1, 1, 3, 3}, {1, 2, 3, 4, 9, 5, 6, 7, 8});
  const Tensor g = DescriptorGradient(map, Tensor({1, 5}, {1, 10, 100, 1000, 10000}));
  EXPECT_EQ(g.values(), std::vector<float>({0, 0, 0, 0, 11111, 0, 0, 0, 0}));
  // The centre is now small: the maxima are 9 (whole map and TL), 5 (TR), 7 (BL), 8 (BR).
  const Tensor corners({1, 1, 3, 3}, {9, 2, 3, 4, 0, 5, 6, 7, 8});
  const Tensor h = DescriptorGradient(corners, Tensor({1, 5}, {1, 10, 100, 1000, 10000}));
  EXPECT_EQ(h.values(), std::vector<float>({11, 0, 0, 0, 0, 100, 0, 1000, 10000}));
  // A fully connected output takes the descriptor gradient as it is.
  const Tensor fc({2, 3}, {1, -2, 3, 4, 5, 6});
  const Tensor d({2, 3}, {0.5f, 1, 2, 3, 4, 5});
  EXPECT_EQ(DescriptorGradient(fc, d).values(), d.values());
  EXPECT_THROW(DescriptorGradient(map, Tensor({1, 4})), Error);
}

TEST(DescriptorGradient, MatchesFiniteDifferencesOnRandomMaps) {
  // Shuffled evenly spaced values: no step crosses another value, the descriptor is linear
  // around them, so central differences are exact up to rounding.
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<float> uniform(-1.0f, 1.0f);
  for (const auto& [h, w] : std::vector<std::pair<int64_t, int64_t>>{{13, 13}, {4, 6}, {2, 1}}) {
    Tensor maps({2, 3, h, w});
    for (int64_t i = 0; i < maps.size(); ++i) {
      maps.data()[i] =
          -1.0f + 2.0f * (static_cast<float>(i) + 0.5f) / static_cast<float>(maps.size());
    }
    std::shuffle(maps.values().begin(), maps.values().end(), rng);
    const int64_t length = DescriptorLength(maps.shape());
    Tensor weights({2, length});
    for (float& v : weights.values()) v = uniform(rng);
    auto f = [&](const Tensor& x) {
      const Tensor d = ComputeDescriptors(x);
      double sum = 0;
      for (int64_t i = 0; i < d.size(); ++i) sum += double(weights.data()[i]) * d.data()[i];
      return sum;
    };
    const Tensor g = DescriptorGradient(maps, weights);
    const float step = 1e-4f;
    Tensor probe = maps;
    for (int64_t i = 0; i < maps.size(); ++i) {
      probe.data()[i] = maps.data()[i] + step;
      const double up = f(probe);
      probe.data()[i] = maps.data()[i] - step;
      const double down = f(probe);
      probe.data()[i] = maps.data()[i];
      const double fd = (up - down) / (double(maps.data()[i] + step) - (maps.data()[i] - step));
      EXPECT_NEAR(g.data()[i], fd, 1e-3) << h << "x" << w << " element " << i;
    }
  }
}

// A token tensor N x T x C is described as the C maps of its patch tokens on the patch grid
// (token prefix + r * cols + c at row r, column c); the prefix tokens are left out.
TEST(ComputeDescriptors, TokenTensorsOnThePatchGrid) {
  std::mt19937 rng(13);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  const TokenGrid grid{2, 3, 5};
  const int64_t n = 2, c = 4, t = 2 + 15;
  Tensor tokens({n, t, c});
  for (float& v : tokens.values()) v = u(rng);
  // A prefix token larger than everything: it must not reach the descriptor.
  tokens.values()[0] = 100.0f;
  Tensor maps({n, c, 3, 5});
  for (int64_t i = 0; i < n; ++i) {
    for (int64_t p = 0; p < 15; ++p) {
      for (int64_t ch = 0; ch < c; ++ch) {
        maps.values()[(i * c + ch) * 15 + p] = tokens.data()[(i * t + 2 + p) * c + ch];
      }
    }
  }
  EXPECT_EQ(DescriptorLength(tokens.shape(), grid), 5 * c);
  EXPECT_EQ(ComputeDescriptors(tokens, grid).values(), ComputeDescriptors(maps).values());
  EXPECT_EQ(ComputeDescriptors(tokens, grid).dim(1), 5 * c);
  // One patch (a 1 x 1 grid): the raw C values of the patch token, as for an N x C x 1 x 1 map.
  EXPECT_EQ(DescriptorLength({1, 3, c}, TokenGrid{2, 1, 1}), c);

  // The gradient: the maps' gradient back on the patch tokens, zero on the prefix tokens.
  Tensor weights({n, 5 * c});
  for (float& v : weights.values()) v = u(rng);
  const Tensor g = DescriptorGradient(tokens, weights, grid);
  const Tensor gm = DescriptorGradient(maps, weights);
  ASSERT_EQ(g.shape(), tokens.shape());
  for (int64_t i = 0; i < n; ++i) {
    for (int64_t k = 0; k < t; ++k) {
      for (int64_t ch = 0; ch < c; ++ch) {
        const float want = k < 2 ? 0.0f : gm.data()[(i * c + ch) * 15 + (k - 2)];
        EXPECT_EQ(g.data()[(i * t + k) * c + ch], want) << i << " " << k << " " << ch;
      }
    }
  }

  // Without a grid, or with one that does not fit T, a token tensor is refused.
  try {
    DescriptorLength(tokens.shape());
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), ::testing::HasSubstr("2x17x4 is a token tensor (N x T x C); describing "
                                               "it needs the model's token_layout"));
  }
  try {
    ComputeDescriptors(tokens, TokenGrid{1, 3, 3});
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), ::testing::HasSubstr("token tensor of shape 2x17x4 does not hold 1 "
                                               "prefix tokens and a 3 x 3 patch grid"));
  }
}

}  // namespace
}  // namespace vprfilter
