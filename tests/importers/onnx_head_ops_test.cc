// LogSoftmax, LpNormalization, Einsum (matrix products), Tile and Range through the importer and
// the engine, against plain loops; and the refusals naming the node, the op and what is not
// supported.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <string>
#include <vector>

#include "importers/onnx_model_builder.h"
#include "vprfilter/core/error.h"
#include "vprfilter/importers/onnx_importer.h"
#include "vprfilter/network/network.h"

namespace vprfilter {
namespace {

using ::testing::HasSubstr;

std::string ImportError(const std::string& path) {
  try {
    Network net(ImportOnnx(path));
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

Tensor Filled(const Shape& shape, float scale = 0.1f) {
  Tensor t(shape);
  for (int64_t i = 0; i < t.size(); ++i)
    t.data()[i] = scale * static_cast<float>((i * 7) % 23 - 11);
  return t;
}

void ExpectNear(const Tensor& got, const Tensor& want, float tolerance = 1e-5f) {
  ASSERT_EQ(got.shape(), want.shape());
  for (int64_t i = 0; i < want.size(); ++i) {
    EXPECT_NEAR(got.data()[i], want.data()[i], tolerance * (1 + std::abs(want.data()[i]))) << i;
  }
}

Tensor Forward1(ModelBuilder& b, const Tensor& x, const std::string& output) {
  testing::TempDir dir;
  Network net(ImportOnnx(b.Save(dir)));
  return net.Forward(x, {output}).at(0);
}

// Einsum over letters only ("abij,jk->abik"), in double: every combination of the labels.
Tensor RefEinsum(const std::string& equation, const Tensor& a, const Tensor& b) {
  const size_t comma = equation.find(','), arrow = equation.find("->");
  const std::string la = equation.substr(0, comma),
                    lb = equation.substr(comma + 1, arrow - comma - 1),
                    lo = equation.substr(arrow + 2);
  std::map<char, int64_t> size;
  for (size_t d = 0; d < la.size(); ++d) size[la[d]] = a.dim(static_cast<int>(d));
  for (size_t d = 0; d < lb.size(); ++d) size[lb[d]] = b.dim(static_cast<int>(d));
  Shape out_shape;
  for (char c : lo) out_shape.push_back(size[c]);
  std::vector<double> out(static_cast<size_t>(NumElements(out_shape)), 0.0);
  std::map<char, int64_t> at;
  for (const auto& [c, n] : size) at[c] = 0;
  auto offset = [&](const std::string& labels) {
    int64_t o = 0;
    for (char c : labels) o = o * size[c] + at[c];
    return o;
  };
  for (;;) {
    out[offset(lo)] += static_cast<double>(a.data()[offset(la)]) * b.data()[offset(lb)];
    auto it = at.begin();
    for (; it != at.end(); ++it) {
      if (++it->second < size[it->first]) break;
      it->second = 0;
    }
    if (it == at.end()) break;
  }
  return Tensor(out_shape, std::vector<float>(out.begin(), out.end()));
}

TEST(OnnxHeadOpsTest, LogSoftmaxOnEveryAxisAndOpset) {
  for (int64_t opset : {11, 13}) {
    for (int64_t axis : {1, 2, -1}) {
      SCOPED_TRACE("opset " + std::to_string(opset) + " axis " + std::to_string(axis));
      ModelBuilder b(opset, {1, 3, 4});
      SetInt(b.Node("LogSoftmax", {"data"}, {"y"}), "axis", axis);
      const Tensor x = Filled({2, 3, 4}, 0.7f);
      // Opset < 13 normalises over all dims from `axis` on, opset 13 over `axis` alone.
      const int64_t a = axis < 0 ? axis + 3 : axis;
      Tensor want(x.shape());
      for (int64_t n = 0; n < 2; ++n) {
        for (int64_t i = 0; i < 12; ++i) {
          const int64_t row = i / 4, col = i % 4;
          auto member = [&](int64_t j) {
            if (opset < 13) return a == 1 || j / 4 == row;
            return a == 1 ? j % 4 == col : j / 4 == row;
          };
          double max = -INFINITY, sum = 0;
          for (int64_t j = 0; j < 12; ++j) {
            if (member(j)) max = std::max<double>(max, x.data()[n * 12 + j]);
          }
          for (int64_t j = 0; j < 12; ++j) {
            if (member(j)) sum += std::exp(x.data()[n * 12 + j] - max);
          }
          want.data()[n * 12 + i] = static_cast<float>(x.data()[n * 12 + i] - max - std::log(sum));
        }
      }
      ExpectNear(Forward1(b, x, "y"), want);
    }
  }
}

TEST(OnnxHeadOpsTest, LpNormalizationP1AndP2) {
  for (int64_t p : {1, 2}) {
    for (int64_t axis : {1, -1}) {
      SCOPED_TRACE("p " + std::to_string(p) + " axis " + std::to_string(axis));
      ModelBuilder b(13, {1, 3, 4});
      auto& node = b.Node("LpNormalization", {"data"}, {"y"});
      SetInt(node, "p", p);
      SetInt(node, "axis", axis);
      const Tensor x = Filled({2, 3, 4});
      Tensor want(x.shape());
      for (int64_t i = 0; i < x.size(); ++i) {
        const int64_t n = i / 12, row = (i % 12) / 4, col = i % 4;
        double norm = 0;
        for (int64_t j = 0; j < (axis == 1 ? 3 : 4); ++j) {
          const float v = x.data()[axis == 1 ? n * 12 + j * 4 + col : n * 12 + row * 4 + j];
          norm += p == 1 ? std::abs(v) : v * v;
        }
        want.data()[i] = static_cast<float>(x.data()[i] / (p == 1 ? norm : std::sqrt(norm)));
      }
      ExpectNear(Forward1(b, x, "y"), want);
    }
  }
}

TEST(OnnxHeadOpsTest, LpNormalizationRefusals) {
  for (const auto& [attr, value, message] :
       {std::tuple{"p", 3, "has p 3; only p 1 and 2"},
        std::tuple{"axis", 0, "normalises over the batch dimension"}}) {
    ModelBuilder b(13, {1, 3, 4});
    SetInt(b.Node("LpNormalization", {"data"}, {"y"}), attr, value);
    testing::TempDir dir;
    const std::string error = ImportError(b.Save(dir));
    EXPECT_THAT(error, HasSubstr("node 'y_node' (op 'LpNormalization')"));
    EXPECT_THAT(error, HasSubstr(message));
  }
}

// Einsum with a constant right-hand side: `equation` for the importer, `letters` (the same
// without an ellipsis) for the reference.
void CheckWeightEinsum(const std::string& equation, const std::string& letters,
                       const Shape& x_shape, const Shape& w_shape) {
  SCOPED_TRACE(equation);
  ModelBuilder b(13, x_shape);
  const Tensor w = Filled(w_shape, 0.3f);
  b.Floats("w", w_shape, w.values());
  SetString(b.Node("Einsum", {"data", "w"}, {"y"}), "equation", equation);
  Shape batched = x_shape;
  batched[0] = 2;
  const Tensor x = Filled(batched);
  ExpectNear(Forward1(b, x, "y"), RefEinsum(letters, x, w));
}

TEST(OnnxHeadOpsTest, EinsumWithWeights) {
  CheckWeightEinsum("bnd,dk->bnk", "bnd,dk->bnk", {1, 3, 4}, {4, 5});
  CheckWeightEinsum("...ij,...jk->...ik", "abij,jk->abik", {1, 2, 3, 4}, {4, 5});
  CheckWeightEinsum("bji,jk->bki", "bji,jk->bki", {1, 4, 3}, {4, 5});  // transposed in and out
  CheckWeightEinsum("bnd,kd->bnk", "bnd,kd->bnk", {1, 3, 4}, {5, 4});  // x W^T
  CheckWeightEinsum("bhnd,de->bhne", "bhnd,de->bhne", {1, 2, 3, 4}, {4, 2});
  CheckWeightEinsum("bcd,dek->bcek", "bcd,dek->bcek", {1, 3, 4}, {4, 2, 3});  // split columns
  CheckWeightEinsum("bij , jk", "bij,jk->bik", {1, 3, 4}, {4, 5});            // implicit output
}

TEST(OnnxHeadOpsTest, EinsumWithTheConstantFirst) {
  ModelBuilder b(13, {1, 3, 4});
  const Tensor w = Filled({4, 5}, 0.3f);
  b.Floats("w", {4, 5}, w.values());
  SetString(b.Node("Einsum", {"w", "data"}, {"y"}), "equation", "dk,bnd->bnk");
  const Tensor x = Filled({2, 3, 4});
  ExpectNear(Forward1(b, x, "y"), RefEinsum("bnd,dk->bnk", x, w));
}

// Einsum of two computed tensors: x and x + c.
void CheckTwoTensorEinsum(const std::string& equation, const Shape& x_shape) {
  SCOPED_TRACE(equation);
  ModelBuilder b(13, x_shape);
  const Tensor c = Filled(x_shape, 0.05f);
  b.Floats("c", x_shape, c.values());
  b.Node("Add", {"data", "c"}, {"other"});
  SetString(b.Node("Einsum", {"data", "other"}, {"y"}), "equation", equation);
  Shape batched = x_shape;
  batched[0] = 2;
  const Tensor x = Filled(batched);
  Tensor other = x;
  for (int64_t i = 0; i < x.size(); ++i) other.data()[i] += c.data()[i % c.size()];
  ExpectNear(Forward1(b, x, "y"), RefEinsum(equation, x, other));
}

TEST(OnnxHeadOpsTest, EinsumOfTwoComputedTensors) {
  CheckTwoTensorEinsum("bhid,bhjd->bhij", {1, 2, 3, 4});  // attention scores
  CheckTwoTensorEinsum("bij,bjk->bik", {1, 3, 3});
  CheckTwoTensorEinsum("bhij,bhjd->bhid", {1, 2, 3, 3});
  CheckTwoTensorEinsum("bij,bkj->bki", {1, 3, 4});
  CheckTwoTensorEinsum("bij,bij->bji", {1, 3, 4});  // no contraction: an element-wise product
}

TEST(OnnxHeadOpsTest, EinsumRefusalsNameTheEquation) {
  struct Case {
    std::string equation;
    std::string message;
  };
  for (const Case& c : std::vector<Case>{
           {"bii,bij->bij", "twice in operand 0 (a diagonal)"},
           {"bij,bjk->bi", "is summed over in one operand"},
           {"bij,bjk->ikb", "moves or contracts the batch dimension"},
           {"bij,bjk->bil", "without an operand naming it"},
           {"bi,bjk->bik", "names 2 dims of a rank-3 input"},
           {"bij,bjk->b!k", "not a valid Einsum equation"},
       }) {
    SCOPED_TRACE(c.equation);
    ModelBuilder b(13, {1, 3, 3});
    b.Floats("w", {1, 3, 3}, Iota(9));
    SetString(b.Node("Einsum", {"data", "w"}, {"y"}), "equation", c.equation);
    testing::TempDir dir;
    const std::string error = ImportError(b.Save(dir));
    EXPECT_THAT(error, HasSubstr("node 'y_node' (op 'Einsum') has equation '" + c.equation + "'"));
    EXPECT_THAT(error, HasSubstr(c.message));
  }
  ModelBuilder b(13, {1, 3, 3});
  SetString(b.Node("Einsum", {"data"}, {"y"}), "equation", "bij->bji");
  testing::TempDir dir;
  EXPECT_THAT(ImportError(b.Save(dir)), HasSubstr("only matrix products of two operands"));
}

TEST(OnnxHeadOpsTest, TileOfAComputedTensor) {
  ModelBuilder b(13, {1, 2, 3});
  b.Ints("repeats", {3}, {1, 2, 3});
  b.Node("Tile", {"data", "repeats"}, {"y"});
  const Tensor x = Filled({2, 2, 3});
  Tensor want({2, 4, 9});
  for (int64_t n = 0; n < 2; ++n) {
    for (int64_t i = 0; i < 4; ++i) {
      for (int64_t j = 0; j < 9; ++j)
        want.data()[(n * 4 + i) * 9 + j] = x.data()[(n * 2 + i % 2) * 3 + j % 3];
    }
  }
  ExpectNear(Forward1(b, x, "y"), want, 0.0f);
}

// A channel Tile read by a convolution: the engine may keep the concatenation as parts.
TEST(OnnxHeadOpsTest, TileOfChannelsIntoAConvolution) {
  ModelBuilder b(13, {1, 2, 4, 4});
  b.Ints("repeats", {4}, {1, 3, 1, 1});
  b.Node("Tile", {"data", "repeats"}, {"tiled"});
  const std::vector<float> w = Iota(12, -5.0f);  // 2 outputs x 6 channels, 1 x 1
  b.Floats("w", {2, 6, 1, 1}, w);
  b.Node("Conv", {"tiled", "w"}, {"y"});
  const Tensor x = Filled({2, 2, 4, 4});
  Tensor want({2, 2, 4, 4});
  for (int64_t n = 0; n < 2; ++n) {
    for (int64_t o = 0; o < 2; ++o) {
      for (int64_t p = 0; p < 16; ++p) {
        double s = 0;
        for (int64_t c = 0; c < 6; ++c) s += w[o * 6 + c] * x.data()[(n * 2 + c % 2) * 16 + p];
        want.data()[(n * 2 + o) * 16 + p] = static_cast<float>(s);
      }
    }
  }
  ExpectNear(Forward1(b, x, "y"), want);
}

TEST(OnnxHeadOpsTest, TileOfAConstantIsFolded) {
  ModelBuilder b(13, {1, 2, 6});
  b.Floats("c", {1, 2, 3}, Iota(6));
  b.Ints("repeats", {3}, {1, 1, 2});
  b.Node("Tile", {"c", "repeats"}, {"tiled"});
  b.Node("Add", {"data", "tiled"}, {"y"});
  testing::TempDir dir;
  const NetworkDef def = ImportOnnx(b.Save(dir));
  ASSERT_EQ(def.layers.size(), 1u);  // the Add alone, its constant the folded Tile
  const std::vector<float> expected = {1, 2, 3, 1, 2, 3, 4, 5, 6, 4, 5, 6};
  EXPECT_EQ(def.layers[0].blobs.at(0).values(), expected);
}

TEST(OnnxHeadOpsTest, TileRefusesRepeatingTheBatch) {
  ModelBuilder b(13, {1, 2, 3});
  b.Ints("repeats", {3}, {2, 1, 1});
  b.Node("Tile", {"data", "repeats"}, {"y"});
  testing::TempDir dir;
  const std::string error = ImportError(b.Save(dir));
  EXPECT_THAT(error, HasSubstr("node 'y_node' (op 'Tile') repeats the batch dimension"));
}

TEST(OnnxHeadOpsTest, RangeIsFolded) {
  ModelBuilder b(13, {1, 5, 2});
  // Integer: indices 1, 3 for a Gather; float: 0.5, 1.5 added to every row.
  b.Ints("start", {}, {1});
  b.Ints("limit", {}, {5});
  b.Ints("delta", {}, {2});
  b.Node("Range", {"start", "limit", "delta"}, {"indices"});
  SetInt(b.Node("Gather", {"data", "indices"}, {"rows"}), "axis", 1);
  b.Floats("fstart", {}, {0.5f});
  b.Floats("flimit", {}, {2.0f});
  b.Floats("fdelta", {}, {1.0f});
  b.Node("Range", {"fstart", "flimit", "fdelta"}, {"offsets"});
  b.Node("Add", {"rows", "offsets"}, {"y"});
  const Tensor x = Filled({2, 5, 2});
  Tensor want({2, 2, 2});
  for (int64_t n = 0; n < 2; ++n) {
    for (int64_t i = 0; i < 2; ++i) {
      for (int64_t j = 0; j < 2; ++j) {
        want.data()[(n * 2 + i) * 2 + j] = x.data()[(n * 5 + 1 + 2 * i) * 2 + j] + 0.5f + j;
      }
    }
  }
  ExpectNear(Forward1(b, x, "y"), want, 0.0f);
}

TEST(OnnxHeadOpsTest, RangeWithDeltaZeroIsRefused) {
  ModelBuilder b(13, {1, 3});
  b.Ints("start", {}, {0});
  b.Ints("limit", {}, {3});
  b.Ints("zero", {}, {0});
  b.Node("Range", {"start", "limit", "zero"}, {"indices"});
  SetInt(b.Node("Gather", {"data", "indices"}, {"y"}), "axis", 1);
  testing::TempDir dir;
  EXPECT_THAT(ImportError(b.Save(dir)), HasSubstr("node 'indices_node' (op 'Range') has delta 0"));
}

TEST(OnnxHeadOpsTest, RangeOfAComputedTensorIsRefused) {
  ModelBuilder b(13, {1, 1});
  b.Floats("limit", {}, {5.0f});
  b.Floats("delta", {}, {1.0f});
  b.Node("Range", {"data", "limit", "delta"}, {"y"});
  testing::TempDir dir;
  const std::string error = ImportError(b.Save(dir));
  EXPECT_THAT(error, HasSubstr("node 'y_node' (op 'Range') is not supported on tensors computed"));
}

}  // namespace
}  // namespace vprfilter
