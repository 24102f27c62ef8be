// Slices of computed tensors (Slice, Gather, Split), the Transpose that moves the batch and the
// Gathers that resolve it (DINOv2's qkv), and Resize folded on constants (position embeddings).

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "importers/onnx_model_builder.h"
#include "vprfilter/core/error.h"
#include "vprfilter/importers/onnx_importer.h"
#include "vprfilter/network/network.h"

namespace vprfilter {
namespace {

using ::testing::HasSubstr;

constexpr int64_t kToEnd = std::numeric_limits<int64_t>::max();    // what torch writes for "x[1:]"
constexpr int64_t kToStart = std::numeric_limits<int64_t>::min();  // and for "x[3::-2]"

std::string ImportError(const std::string& path) {
  try {
    ImportOnnx(path);
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

// Element (b, i, j) of a batch of 3-D tensors filled with b * 100 + i * 10 + j.
Tensor Numbered(const Shape& shape) {
  Tensor t(shape);
  for (int64_t b = 0; b < shape[0]; ++b) {
    for (int64_t i = 0; i < shape[1]; ++i) {
      for (int64_t j = 0; j < shape[2]; ++j) {
        t.data()[(b * shape[1] + i) * shape[2] + j] = static_cast<float>(b * 100 + i * 10 + j);
      }
    }
  }
  return t;
}

TEST(OnnxSliceTest, SliceGatherAndSplitOfTokens) {
  ModelBuilder b(17, {1, 5, 4});
  b.Ints("one", {1}, {1});
  b.Ints("to_end", {1}, {kToEnd});
  b.Ints("axis1", {1}, {1});
  b.Node("Slice", {"data", "one", "to_end", "axis1"}, {"patches"});  // x[:, 1:]
  b.Ints("three", {1}, {3});
  b.Ints("to_start", {1}, {kToStart});
  b.Ints("axis2", {1}, {2});
  b.Ints("minus_two", {1}, {-2});
  // x[:, :, 3::-2]: backwards in steps of 2 over the channels
  b.Node("Slice", {"data", "three", "to_start", "axis2", "minus_two"}, {"backwards"});
  b.Ints("zero", {}, {0});
  auto& cls = b.Node("Gather", {"data", "zero"}, {"cls"});  // x[:, 0]
  SetInt(cls, "axis", 1);
  b.Ints("every_other", {2}, {0, 2});
  auto& even = b.Node("Gather", {"data", "every_other"}, {"even"});
  SetInt(even, "axis", 2);
  b.Ints("sizes", {2}, {2, 3});
  auto& split = b.Node("Split", {"data", "sizes"}, {"head", "tail"});
  SetInt(split, "axis", 1);
  testing::TempDir dir;
  const NetworkDef def = ImportOnnx(b.Save(dir));
  Network net(def);
  const Tensor x = Numbered({2, 5, 4});
  const auto out = net.Forward(x, {"patches", "backwards", "cls", "even", "head", "tail"});
  EXPECT_EQ(out[0].shape(), (Shape{2, 4, 4}));
  EXPECT_EQ(out[1].shape(), (Shape{2, 5, 2}));
  EXPECT_EQ(out[2].shape(), (Shape{2, 4}));
  EXPECT_EQ(out[3].shape(), (Shape{2, 5, 2}));
  EXPECT_EQ(out[4].shape(), (Shape{2, 2, 4}));
  EXPECT_EQ(out[5].shape(), (Shape{2, 3, 4}));
  for (int64_t n = 0; n < 2; ++n) {
    for (int64_t i = 0; i < 5; ++i) {
      for (int64_t j = 0; j < 4; ++j) {
        const float v = x.data()[(n * 5 + i) * 4 + j];
        if (i >= 1) {
          EXPECT_EQ(out[0].data()[(n * 4 + i - 1) * 4 + j], v);
        }
        if (j == 3 || j == 1) {
          EXPECT_EQ(out[1].data()[(n * 5 + i) * 2 + (3 - j) / 2], v);
        }
        if (i == 0) {
          EXPECT_EQ(out[2].data()[n * 4 + j], v);
        }
        if (j % 2 == 0) {
          EXPECT_EQ(out[3].data()[(n * 5 + i) * 2 + j / 2], v);
        }
        if (i < 2) {
          EXPECT_EQ(out[4].data()[(n * 2 + i) * 4 + j], v);
        }
        if (i >= 2) {
          EXPECT_EQ(out[5].data()[(n * 3 + i - 2) * 4 + j], v);
        }
      }
    }
  }
}

// qkv (N x T x 3*H*D) -> reshape (N, T, 3, H, D) -> permute(2, 0, 3, 1, 4) -> qkv[0], qkv[1],
// qkv[2], each N x H x T x D, without the engine ever moving the batch.
TEST(OnnxSliceTest, GathersResolveATransposeThatMovesTheBatch) {
  const int64_t tokens = 3, heads = 2, dim = 2;
  ModelBuilder b(17, {1, tokens, 3 * heads * dim});
  b.Ints("split_heads", {5}, {0, tokens, 3, heads, dim});
  b.Node("Reshape", {"data", "split_heads"}, {"qkv5"});
  auto& t = b.Node("Transpose", {"qkv5"}, {"qkv"});
  SetInts(t, "perm", {2, 0, 3, 1, 4});
  const std::vector<std::string> names = {"q", "k", "v"}, indices = {"i0", "i1", "i2"};
  for (int k = 0; k < 3; ++k) {
    b.Ints(indices[k], {}, {k});
    b.Node("Gather", {"qkv", indices[k]}, {names[k]});
  }
  testing::TempDir dir;
  Network net(ImportOnnx(b.Save(dir)));
  const int64_t batch = 2, width = 3 * heads * dim;
  Tensor x({batch, tokens, width});
  for (int64_t i = 0; i < x.size(); ++i) x.data()[i] = static_cast<float>(i);
  const auto out = net.Forward(x, {"q", "k", "v"});
  for (int k = 0; k < 3; ++k) {
    ASSERT_EQ(out[k].shape(), (Shape{batch, heads, tokens, dim}));
    for (int64_t n = 0; n < batch; ++n) {
      for (int64_t h = 0; h < heads; ++h) {
        for (int64_t i = 0; i < tokens; ++i) {
          for (int64_t d = 0; d < dim; ++d) {
            const float expected = x.data()[(n * tokens + i) * width + (k * heads + h) * dim + d];
            EXPECT_EQ(out[k].data()[((n * heads + h) * tokens + i) * dim + d], expected);
          }
        }
      }
    }
  }
}

TEST(OnnxSliceTest, WhatCannotBeSlicedIsRefusedNamingTheNode) {
  {  // a Transpose that moves the batch, read by anything but a Gather on its axis 0
    ModelBuilder b(17, {1, 3, 4});
    auto& t = b.Node("Transpose", {"data"}, {"t"}, "move_batch");
    SetInts(t, "perm", {1, 0, 2});
    b.Node("Relu", {"t"}, {"r"}, "reader");
    testing::TempDir dir;
    EXPECT_THAT(ImportError(b.Save(dir)),
                HasSubstr("node 'reader' (op 'Relu') reads 't', the output of a Transpose that "
                          "moves the batch dimension (perm 1x0x2)"));
  }
  {  // the batch itself
    ModelBuilder b(17, {1, 3, 4});
    b.Ints("zero", {1}, {0});
    b.Ints("one", {1}, {1});
    b.Node("Slice", {"data", "zero", "one", "zero"}, {"s"}, "batch_slice");
    testing::TempDir dir;
    EXPECT_THAT(ImportError(b.Save(dir)),
                HasSubstr("node 'batch_slice' (op 'Slice') slices the batch dimension"));
  }
  {  // indices that are not a strided slice
    ModelBuilder b(17, {1, 3, 4});
    b.Ints("idx", {3}, {0, 2, 3});
    auto& g = b.Node("Gather", {"data", "idx"}, {"g"}, "uneven");
    SetInt(g, "axis", 2);
    testing::TempDir dir;
    EXPECT_THAT(ImportError(b.Save(dir)),
                HasSubstr("node 'uneven' (op 'Gather') gathers indices 0x2x3, which are not "
                          "evenly spaced"));
  }
  {  // split sizes that do not add up
    ModelBuilder b(17, {1, 3, 4});
    b.Ints("sizes", {2}, {1, 1});
    auto& s = b.Node("Split", {"data", "sizes"}, {"a", "b"}, "short_split");
    SetInt(s, "axis", 1);
    testing::TempDir dir;
    EXPECT_THAT(ImportError(b.Save(dir)),
                HasSubstr("node 'short_split' (op 'Split') has split sizes 1x1 for 2 outputs of "
                          "a dim of 3"));
  }
}

// A constant 1 x 1 x 2 x 2 grid resized to 4 x 4 and added to the input: with a zero input the
// network's output is the folded resize. References: ONNX's formulas written out by hand.
TEST(OnnxSliceTest, ResizeOfAConstantIsFoldedForEveryMode) {
  struct Case {
    std::string mode, coordinates;
    std::vector<float> row;  // the 1-D resize of [0, 1] to 4 values
  };
  // half_pixel 2 -> 4 reads the input at -0.25, 0.25, 0.75, 1.25.
  auto cubic = [](double d) {  // a = -0.75
    d = std::abs(d);
    const double a = -0.75;
    if (d <= 1) return ((a + 2) * d - (a + 3)) * d * d + 1;
    return d < 2 ? ((a * d - 5 * a) * d + 8 * a) * d - 4 * a : 0.0;
  };
  auto cubic_at = [&](double s) {  // the row [0, 1], edges replicated
    const double base = std::floor(s), t = s - base;
    double v = 0;
    for (int k = -1; k <= 2; ++k) {
      const int j = std::clamp(static_cast<int>(base) + k, 0, 1);
      v += cubic(t - k) * j;
    }
    return static_cast<float>(v);
  };
  const std::vector<Case> cases = {
      {"nearest", "asymmetric", {0, 0, 1, 1}},
      {"linear", "half_pixel", {0, 0.25f, 0.75f, 1}},
      {"linear", "align_corners", {0, 1 / 3.0f, 2 / 3.0f, 1}},
      {"cubic", "half_pixel", {cubic_at(-0.25), cubic_at(0.25), cubic_at(0.75), cubic_at(1.25)}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.mode + " " + c.coordinates);
    ModelBuilder b(17, {1, 1, 4, 4});
    b.Floats("grid", {1, 1, 2, 2}, {0, 1, 2, 3});
    b.Ints("sizes", {4}, {1, 1, 4, 4});
    auto& r = b.Node("Resize", {"grid", "", "", "sizes"}, {"resized"});
    SetString(r, "mode", c.mode);
    SetString(r, "coordinate_transformation_mode", c.coordinates);
    b.Node("Add", {"data", "resized"}, {"out"});
    testing::TempDir dir;
    Network net(ImportOnnx(b.Save(dir)));
    const Tensor out = net.Forward(Tensor({1, 1, 4, 4}, 0.0f), {"out"})[0];
    // Separable: the grid is [0, 1] + [0, 2]^T, so output row 0 is row + 2 * row[0] (the vertical
    // resize of [0, 2] at row 0), and the rows differ by the same amount in every column.
    for (int j = 0; j < 4; ++j) {
      EXPECT_NEAR(out.data()[j], c.row[j] + 2 * c.row[0], 1e-6f) << "column " << j;
    }
    for (int i = 1; i < 4; ++i) {
      const float shift = out.data()[i * 4] - out.data()[0];
      for (int j = 0; j < 4; ++j) EXPECT_NEAR(out.data()[i * 4 + j] - out.data()[j], shift, 1e-5f);
    }
  }
}

TEST(OnnxSliceTest, ResizeOptionsOutsideTheSupportedSetAreRefused) {
  ModelBuilder b(18, {1, 1, 4, 4});
  b.Floats("grid", {1, 1, 2, 2}, {0, 1, 2, 3});
  b.Ints("sizes", {4}, {1, 1, 4, 4});
  auto& r = b.Node("Resize", {"grid", "", "", "sizes"}, {"resized"}, "smooth");
  SetString(r, "mode", "linear");
  SetInt(r, "antialias", 1);
  b.Node("Add", {"data", "resized"}, {"out"});
  testing::TempDir dir;
  EXPECT_THAT(ImportError(b.Save(dir)),
              HasSubstr("node 'smooth' (op 'Resize') has antialias 1, which is not supported"));
}

// BoQ's learned queries, expanded to the export's batch of 1 and multiplied by a weight: an op
// on constants that folding does not evaluate is computed per image from a kConstant layer.
TEST(OnnxSliceTest, AnOpOnConstantsOnlyIsComputedPerImage) {
  ModelBuilder b(17, {1, 2, 2});
  b.Floats("queries", {1, 2, 3}, {1, 2, 3, 4, 5, 6});
  b.Floats("w", {3, 2}, {1, 0, 0, 1, 1, 1});
  b.Node("MatMul", {"queries", "w"}, {"projected"});
  b.Node("Add", {"data", "projected"}, {"out"});
  testing::TempDir dir;
  const NetworkDef def = ImportOnnx(b.Save(dir));
  EXPECT_EQ(def.layers.front().type, LayerType::kConstant);
  Network net(def);
  const Tensor out = net.Forward(Tensor({3, 2, 2}, 1.0f), {"out"})[0];
  ASSERT_EQ(out.shape(), (Shape{3, 2, 2}));
  const std::vector<float> per_image = {1 + 4, 1 + 5, 1 + 10, 1 + 11};  // 1 + queries x w
  for (int64_t n = 0; n < 3; ++n) {
    for (int i = 0; i < 4; ++i) EXPECT_FLOAT_EQ(out.data()[n * 4 + i], per_image[i]);
  }
}

}  // namespace
}  // namespace vprfilter
