// Every layer type of the engine against the naive reference implementation, plus the load-time
// simplifications (fusion, folding, aliases), channel zeroing, batch sizes, plan caching and
// errors.

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "net_builder.h"
#include "reference_layers.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/tensor.h"
#include "vprfilter/network/network.h"
#include "vprfilter/network/network_def.h"

namespace vprfilter {
namespace {

using ::testing::HasSubstr;
using Divisor = PoolingParams::AverageDivisor;
using testing::NetBuilder;
using testing::Pooling;
using testing::RandomTensor;
using testing::Rng;

std::string Describe(const PoolingParams& p) {
  return std::string(p.method == PoolMethod::kMax ? "max" : "avg") + " k" +
         std::to_string(p.kernel_h) + "x" + std::to_string(p.kernel_w) + " s" +
         std::to_string(p.stride_h) + "x" + std::to_string(p.stride_w) + " pad " +
         std::to_string(p.pad_top) + "," + std::to_string(p.pad_left) + "," +
         std::to_string(p.pad_bottom) + "," + std::to_string(p.pad_right) +
         (p.ceil_mode ? " ceil" : " floor") + " divisor " +
         std::to_string(static_cast<int>(p.divisor)) + (p.global ? " global" : "");
}

// max |ours - ref| <= 1e-4 * max(1, max |ref|).
void ExpectMatches(const Tensor& ours, const Tensor& ref, const std::string& what) {
  ASSERT_EQ(ShapeToString(ours.shape()), ShapeToString(ref.shape())) << what;
  double max_ref = 0.0, max_diff = 0.0;
  int64_t worst = 0;
  for (int64_t i = 0; i < ref.size(); ++i) {
    max_ref = std::max<double>(max_ref, std::fabs(ref.data()[i]));
    const double diff = std::fabs(static_cast<double>(ours.data()[i]) - ref.data()[i]);
    if (!(diff <= max_diff)) {  // also catches NaN
      max_diff = std::isnan(diff) ? INFINITY : diff;
      worst = i;
    }
  }
  EXPECT_LE(max_diff, 1e-4 * std::max(1.0, max_ref))
      << what << ": worst at flat index " << worst << " ours " << ours.data()[worst] << " ref "
      << ref.data()[worst] << " (shape " << ShapeToString(ref.shape()) << ")";
}

// Runs `outputs` through the engine and compares each with the reference.
std::vector<Tensor> CheckOutputs(Network& net, const NetworkDef& def, int64_t batch,
                                 const std::vector<std::string>& outputs,
                                 const std::vector<ChannelZeroing>& zeroings = {},
                                 uint64_t seed = 11) {
  Rng rng(seed);
  Shape shape = def.input_shape;
  shape[0] = batch;
  const Tensor input = RandomTensor(shape, rng);
  std::vector<Tensor> ours = net.Forward(input, outputs, zeroings);
  EXPECT_EQ(ours.size(), outputs.size());
  const auto ref = testing::RunReference(def, input, zeroings);
  for (size_t k = 0; k < outputs.size() && k < ours.size(); ++k) {
    ExpectMatches(ours[k], ref.at(outputs[k]),
                  "output '" + outputs[k] + "' batch " + std::to_string(batch));
  }
  return ours;
}

std::vector<Tensor> Check(const NetworkDef& def, const std::vector<std::string>& outputs,
                          const std::vector<ChannelZeroing>& zeroings = {}, int64_t batch = 2) {
  Network net(def);
  return CheckOutputs(net, def, batch, outputs, zeroings);
}

// The message of the vprfilter::Error thrown by f ("" and a failure if none is thrown).
template <typename F>
std::string ErrorMessage(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  ADD_FAILURE() << "no vprfilter::Error thrown";
  return "";
}

// Runs one case of a loop, turning an exception into a failure of that case only.
template <typename F>
void Case(F&& f) {
  try {
    f();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "exception: " << e.what();
  }
}

const std::vector<int64_t> kChannelCounts = {3, 16, 20};

// --- Convolution -------------------------------------------------------------------------------

struct ConvCase {
  int64_t in, out, kh, kw, sh, sw, pt, pl, pb, pr, dh, dw, groups;
  bool bias;
};

std::string Describe(const ConvCase& c) {
  char text[256];
  std::snprintf(text, sizeof text,
                "%ld->%ld k%ldx%ld s%ldx%ld pad %ld,%ld,%ld,%ld dil %ldx%ld groups %ld bias %d",
                static_cast<long>(c.in), static_cast<long>(c.out), static_cast<long>(c.kh),
                static_cast<long>(c.kw), static_cast<long>(c.sh), static_cast<long>(c.sw),
                static_cast<long>(c.pt), static_cast<long>(c.pl), static_cast<long>(c.pb),
                static_cast<long>(c.pr), static_cast<long>(c.dh), static_cast<long>(c.dw),
                static_cast<long>(c.groups), c.bias ? 1 : 0);
  return text;
}

ConvolutionParams ToParams(const ConvCase& c) {
  ConvolutionParams p;
  p.out_channels = c.out;
  p.kernel_h = c.kh;
  p.kernel_w = c.kw;
  p.stride_h = c.sh;
  p.stride_w = c.sw;
  p.pad_top = c.pt;
  p.pad_left = c.pl;
  p.pad_bottom = c.pb;
  p.pad_right = c.pr;
  p.dilation_h = c.dh;
  p.dilation_w = c.dw;
  p.groups = c.groups;
  p.has_bias = c.bias;
  return p;
}

const std::vector<ConvCase> kConvCases = {
    // in out kh kw sh sw pt pl pb pr dh dw g bias
    {3, 16, 3, 3, 1, 1, 1, 1, 1, 1, 1, 1, 1, true},
    {3, 20, 3, 3, 2, 2, 1, 0, 2, 1, 1, 1, 1, true},    // asymmetric padding, stride 2
    {3, 5, 7, 7, 2, 2, 3, 3, 3, 3, 1, 1, 1, true},     // ResNet-style stem
    {16, 16, 1, 1, 1, 1, 0, 0, 0, 0, 1, 1, 1, true},   // 1x1
    {20, 32, 2, 2, 2, 2, 0, 0, 0, 0, 1, 1, 1, true},   // floor drops the last row/column
    {16, 20, 5, 3, 1, 1, 2, 1, 2, 1, 2, 1, 1, false},  // dilation, no bias
    {20, 20, 3, 3, 1, 1, 1, 1, 1, 1, 1, 1, 20, true},  // depthwise
    {20, 16, 3, 3, 2, 1, 1, 1, 0, 1, 2, 1, 4, true},   // groups 4, stride 2x1, dilation 2x1
    {16, 48, 3, 3, 1, 1, 1, 1, 1, 1, 1, 1, 2, true},   // AlexNet-style 2 groups
    {3, 7, 3, 5, 1, 2, 0, 2, 1, 0, 1, 2, 1, true},     // rectangular kernel, dilation 1x2
};

TEST(NetworkLayersTest, Convolution) {
  for (const ConvCase& c : kConvCases) {
    SCOPED_TRACE(Describe(c));
    NetBuilder b({2, c.in, 7, 9});
    b.Conv("conv", "data", ToParams(c));
    Case([&] { Check(b.def(), {"conv"}); });
  }
}

TEST(NetworkLayersTest, ConvolutionChainOnBlockedLayouts) {
  for (const ConvCase& c : kConvCases) {
    if (c.in == 3) continue;
    SCOPED_TRACE(Describe(c));
    NetBuilder b({2, 3, 9, 11});
    b.Conv("conv0", "data", c.in, 3, 1);
    b.Conv("conv", "conv0", ToParams(c));
    b.Conv("conv2", "conv", 20, 3, 1);
    Case([&] { Check(b.def(), {"conv0", "conv", "conv2"}); });
    Case([&] { Check(b.def(), {"conv2"}); });
  }
}

// --- Element-wise activations ------------------------------------------------------------------

TEST(NetworkLayersTest, ReLUAndLeakyReLU) {
  for (int64_t c : kChannelCounts) {
    SCOPED_TRACE("channels " + std::to_string(c));
    NetBuilder b({2, c, 7, 9});
    b.ReLU("relu", "data");
    b.ReLU("leaky", "data", 0.1f);
    b.Pool("pool", "data", Pooling(PoolMethod::kMax, 2, 1, 0, false));
    b.ReLU("relu_after_pool", "pool", 0.25f);
    Check(b.def(), {"relu", "leaky", "relu_after_pool"});
    Check(b.def(), {"relu_after_pool"});
  }
}

TEST(NetworkLayersTest, Clip) {
  for (int64_t c : kChannelCounts) {
    SCOPED_TRACE("channels " + std::to_string(c));
    NetBuilder b({2, c, 7, 9});
    b.Layer("relu6", LayerType::kClip, {"data"}, ClipParams{0.0f, 0.5f});
    b.Layer("clip", LayerType::kClip, {"data"}, ClipParams{-0.3f, 0.2f});
    b.Conv("conv", "data", 16, 3, 1);
    b.Layer("clip_after_conv", LayerType::kClip, {"conv"}, ClipParams{-0.5f, 0.5f});
    Check(b.def(), {"relu6", "clip", "clip_after_conv"});
  }
}

// --- Pooling -----------------------------------------------------------------------------------

std::vector<PoolingParams> PoolingCases() {
  std::vector<PoolingParams> cases;
  for (PoolMethod m : {PoolMethod::kMax, PoolMethod::kAverage}) {
    cases.push_back(Pooling(m, 3, 2, 0, false));  // ONNX floor
    cases.push_back(Pooling(m, 3, 2, 0, true));   // ceil, same size as floor on 7x9
    cases.push_back(Pooling(m, 2, 2, 0, true));   // ceil adds a border window
    cases.push_back(Pooling(m, 2, 2, 0, false));  // floor drops the last row/column
    cases.push_back(Pooling(m, 3, 2, 1, false));  // padded, floor
    cases.push_back(Pooling(m, 3, 2, 1, true));   // padded, ceil, no extra border
    cases.push_back(Pooling(m, 3, 3, 1, true));   // padded, ceil with an extra border
    cases.push_back(Pooling(m, 2, 3, 1, true));   // ceil, last window dropped (starts in pad)
    cases.push_back(Pooling(m, 1, 2, 0, false));  // subsampling
    PoolingParams asym = Pooling(m, 3, 2, 0, false);
    asym.pad_top = 1;
    asym.pad_right = 2;
    asym.stride_w = 3;
    asym.kernel_w = 4;
    cases.push_back(asym);
    asym.ceil_mode = true;
    cases.push_back(asym);
    PoolingParams global = Pooling(m, 1, 1, 0, false);
    global.global = true;
    cases.push_back(global);
  }
  return cases;
}

TEST(NetworkLayersTest, MaxPooling) {
  for (int64_t c : kChannelCounts) {
    for (const PoolingParams& p : PoolingCases()) {
      if (p.method != PoolMethod::kMax) continue;
      SCOPED_TRACE(Describe(p) + " channels " + std::to_string(c));
      NetBuilder b({2, c, 7, 9});
      b.Pool("pool", "data", p);
      b.Conv("conv", "data", c, 1);
      b.Pool("pool_blocked", "conv", p);  // on the convolution's (blocked) layout
      Case([&] { Check(b.def(), {"pool", "pool_blocked"}); });
    }
  }
}

TEST(NetworkLayersTest, AveragePoolingAllDivisors) {
  for (int64_t c : kChannelCounts) {
    for (Divisor divisor : {Divisor::kExcludePadding, Divisor::kIncludePadding, Divisor::kCaffe}) {
      for (PoolingParams p : PoolingCases()) {
        if (p.method != PoolMethod::kAverage) continue;
        p.divisor = divisor;
        SCOPED_TRACE(Describe(p) + " channels " + std::to_string(c));
        NetBuilder b({2, c, 7, 9});
        b.Pool("pool", "data", p);
        b.Conv("conv", "data", c, 1);
        b.Pool("pool_blocked", "conv", p);
        Case([&] { Check(b.def(), {"pool", "pool_blocked"}); });
      }
    }
  }
}

// --- LRN ---------------------------------------------------------------------------------------

TEST(NetworkLayersTest, LRNAcrossChannels) {
  const std::vector<LRNParams> cases = {
      {5, 1e-4f, 0.75f, 1.0f},  // AlexNet / CaffeNet
      {5, 0.5f, 0.75f, 1.0f},   // large alpha so that the normalisation matters
      {3, 2.0f, 0.5f, 2.0f},
      {7, 1.0f, 1.0f, 1.5f},
  };
  for (int64_t c : kChannelCounts) {
    for (const LRNParams& p : cases) {
      SCOPED_TRACE("local_size " + std::to_string(p.local_size) + " alpha " +
                   std::to_string(p.alpha) + " channels " + std::to_string(c));
      NetBuilder b({2, c, 7, 9});
      b.Layer("norm", LayerType::kLRN, {"data"}, p);
      b.Conv("conv", "data", c, 3, 1);
      b.Layer("norm_blocked", LayerType::kLRN, {"conv"}, p);
      Case([&] { Check(b.def(), {"norm", "norm_blocked"}); });
    }
  }
}

// oneDNN's window for an even size has size - 1 channels, ONNX's has size (c-1 .. c+2 for 4):
// rejected at load time rather than computed differently.
TEST(NetworkLayersTest, LRNWithEvenSizeIsAnError) {
  NetBuilder b({2, 16, 7, 9});
  b.Layer("norm", LayerType::kLRN, {"data"}, LRNParams{4, 1.0f, 0.75f, 1.0f});
  const std::string message = ErrorMessage([&] { Network net(b.def()); });
  EXPECT_THAT(message, HasSubstr("'norm'"));
  EXPECT_THAT(message, HasSubstr("even"));
}

// --- InnerProduct, Flatten, Reshape ------------------------------------------------------------

TEST(NetworkLayersTest, InnerProduct) {
  for (int64_t c : kChannelCounts) {
    SCOPED_TRACE("channels " + std::to_string(c));
    NetBuilder b({2, c, 7, 9});
    b.InnerProduct("fc_input", "data", 10);  // 4-D input flattened from axis 1
    b.Conv("conv", "data", 20, 3, 1, 2);
    b.InnerProduct("fc_conv", "conv", 7, false);  // blocked 4-D input, no bias
    b.InnerProduct("fc_fc", "fc_conv", 16);       // 2-D input
    b.Layer("flat", LayerType::kFlatten, {"conv"}, FlattenParams{1});
    b.InnerProduct("fc_flat", "flat", 5);
    Check(b.def(), {"fc_input", "fc_conv", "fc_fc", "fc_flat"});
    Check(b.def(), {"fc_fc"});
  }
}

TEST(NetworkLayersTest, Flatten) {
  NetBuilder b({2, 20, 7, 9});
  b.Layer("flat_input", LayerType::kFlatten, {"data"}, FlattenParams{1});
  b.Conv("conv", "data", 20, 3, 1);
  b.Layer("flat", LayerType::kFlatten, {"conv"}, FlattenParams{1});
  b.Layer("flat2", LayerType::kFlatten, {"conv"}, FlattenParams{2});
  b.Layer("flat3", LayerType::kFlatten, {"conv"}, FlattenParams{3});
  b.ReLU("relu_flat", "flat", 0.5f);
  Check(b.def(), {"flat_input", "flat", "flat2", "flat3", "relu_flat"});
  Check(b.def(), {"relu_flat"});
  Check(b.def(), {"flat2", "conv"});
}

TEST(NetworkLayersTest, Reshape) {
  NetBuilder b({2, 20, 7, 9});
  b.Layer("reshape_input", LayerType::kReshape, {"data"}, ReshapeParams{{0, -1}});
  b.Conv("conv", "data", 20, 3, 1);
  b.Layer("r1", LayerType::kReshape, {"conv"}, ReshapeParams{{1, 20, 63}});
  b.Layer("r2", LayerType::kReshape, {"conv"}, ReshapeParams{{-1, 5, 28, 9}});
  b.Conv("conv_r2", "r2", 16, 3, 1);  // a convolution reading the reshaped buffer
  b.Layer("r3", LayerType::kReshape, {"conv_r2"}, ReshapeParams{{0, 0, -1}});
  Check(b.def(), {"reshape_input", "r1", "r2", "conv_r2", "r3"});
  Check(b.def(), {"r3"});
}

// --- Concat, Add -------------------------------------------------------------------------------

TEST(NetworkLayersTest, ConcatChannels) {
  NetBuilder b({2, 3, 7, 9});
  b.Conv("a", "data", 16, 3, 1);
  b.Conv("b", "data", 20, 1);
  b.Conv("c", "data", 3, 3, 1);
  b.Layer("cat_ab", LayerType::kConcat, {"a", "b"}, ConcatParams{1});
  b.Layer("cat_bc", LayerType::kConcat, {"b", "c"}, ConcatParams{1});
  b.Layer("cat_input", LayerType::kConcat, {"data", "a", "c", "b"}, ConcatParams{1});
  b.Conv("after", "cat_input", 16, 3, 1);
  Check(b.def(), {"cat_ab", "cat_bc", "cat_input", "after"});
  Check(b.def(), {"after"});
}

// Fire modules: a concatenation read only by convolutions (directly or through pooling) is kept
// in parts and each reader convolution runs per part, adding up; the results must not change,
// whatever else reads or filters the concatenation.
TEST(NetworkLayersTest, ConcatenationsReadByConvolutionsAndPooling) {
  NetBuilder b({2, 8, 11, 11});
  auto fire = [&](const std::string& name, const std::string& input, int64_t squeeze,
                  int64_t expand) {
    const std::string s =
        b.ReLU(name + "/squeeze_relu", b.Conv(name + "/squeeze", input, squeeze, 1));
    const std::string e1 = b.ReLU(name + "/e1_relu", b.Conv(name + "/e1", s, expand, 1));
    const std::string e3 = b.ReLU(name + "/e3_relu", b.Conv(name + "/e3", s, expand, 3, 1));
    return b.Layer(name + "/concat", LayerType::kConcat, {e1, e3}, ConcatParams{1});
  };
  const std::string f2 = fire("fire2", "data", 4, 16);
  const std::string f3 = fire("fire3", f2, 6, 8);
  const std::string both = b.Layer("both", LayerType::kConcat, {f2, f3}, ConcatParams{1});
  const std::string pool = b.Pool("pool", both, Pooling(PoolMethod::kMax, 3, 2, 0, true));
  const std::string f4 = fire("fire4", pool, 5, 12);
  ConvolutionParams grouped;
  grouped.out_channels = 8;
  grouped.groups = 2;
  const std::string g = b.Conv("grouped", f4, grouped);  // two groups: read whole
  const std::string last = b.ReLU("last_relu", b.Conv("last", f4, 7, 3, 1));
  Check(b.def(), {last, g});
  Check(b.def(), {last});
  Check(b.def(), {last, pool});            // the pooling requested: whole
  Check(b.def(), {last, f3});              // a concatenation read by another: whole
  Check(b.def(), {f4});                    // requested only: copied out part by part
  Check(b.def(), {last, f4, both});        // requested and read by convolutions
  Check(b.def(), {last}, {{f3, {1, 5}}});  // filtered: whole
  Check(b.def(), {last}, {{pool, {0, 30}}});
}

TEST(NetworkLayersTest, ConcatOtherAxes) {
  NetBuilder b({2, 20, 7, 9});
  b.Conv("a", "data", 20, 3, 1);
  b.Conv("b", "data", 20, 3, 0);  // 5 x 7
  b.Conv("c", "data", 20, 1);
  b.Pad("b_wide", "b", {0, 0, 0, 0, 0, 0, 0, 2}, 0.25f);  // 5 x 9
  b.Layer("cat_h", LayerType::kConcat, {"a", "b_wide"}, ConcatParams{2});
  b.Layer("cat_w", LayerType::kConcat, {"a", "c", "data"}, ConcatParams{3});
  b.Layer("cat_neg", LayerType::kConcat, {"c", "a"}, ConcatParams{-1});
  b.Layer("flat_a", LayerType::kFlatten, {"a"}, FlattenParams{1});
  b.Layer("flat_b", LayerType::kFlatten, {"b"}, FlattenParams{1});
  b.Layer("cat_2d", LayerType::kConcat, {"flat_a", "flat_b"}, ConcatParams{1});
  Check(b.def(), {"cat_h", "cat_w", "cat_neg", "cat_2d"});
}

TEST(NetworkLayersTest, AddTwoAndThreeInputs) {
  for (int64_t c : kChannelCounts) {
    SCOPED_TRACE("channels " + std::to_string(c));
    NetBuilder b({2, c, 7, 9});
    b.Conv("a", "data", c, 3, 1);
    b.Conv("b", "data", c, 1);
    b.Pool("p", "data", Pooling(PoolMethod::kMax, 3, 1, 1, false));
    b.Layer("add2", LayerType::kAdd, {"a", "b"});
    b.Layer("add3", LayerType::kAdd, {"a", "b", "p"});
    b.Layer("add_input", LayerType::kAdd, {"data", "a"});  // plain + blocked layouts
    b.Layer("add_self", LayerType::kAdd, {"p", "p"});
    b.Layer("add3_input", LayerType::kAdd, {"p", "data", "b"});
    Check(b.def(), {"add2", "add3", "add_input", "add_self", "add3_input"});
    Check(b.def(), {"add3"});
    Check(b.def(), {"add_input"});
  }
}

// --- Softmax -----------------------------------------------------------------------------------

TEST(NetworkLayersTest, Softmax) {
  NetBuilder b({2, 20, 7, 9});
  b.InnerProduct("fc", "data", 10);
  b.Layer("prob", LayerType::kSoftmax, {"fc"}, SoftmaxParams{1, false});
  b.Layer("prob_flat_2d", LayerType::kSoftmax, {"fc"}, SoftmaxParams{1, true});
  b.Conv("conv", "data", 20, 3, 1);
  b.Layer("sm_c", LayerType::kSoftmax, {"conv"}, SoftmaxParams{1, false});
  b.Layer("sm_flat", LayerType::kSoftmax, {"conv"}, SoftmaxParams{1, true});
  b.Layer("sm_last", LayerType::kSoftmax, {"conv"}, SoftmaxParams{-1, false});
  b.Layer("sm_flat2", LayerType::kSoftmax, {"conv"}, SoftmaxParams{2, true});
  b.Layer("sm_input", LayerType::kSoftmax, {"data"}, SoftmaxParams{1, false});
  Check(b.def(), {"prob", "prob_flat_2d", "sm_c", "sm_flat", "sm_last", "sm_flat2", "sm_input"});
}

// LogSoftmax: the softmax's layer with `log`, on every axis and with the opset < 13 coercion.
TEST(NetworkLayersTest, LogSoftmax) {
  NetBuilder b({2, 20, 7, 9});
  b.Conv("conv", "data", 20, 3, 1);
  b.Layer("ls_c", LayerType::kSoftmax, {"conv"}, SoftmaxParams{1, false, true});
  b.Layer("ls_h", LayerType::kSoftmax, {"conv"}, SoftmaxParams{2, false, true});
  b.Layer("ls_last", LayerType::kSoftmax, {"conv"}, SoftmaxParams{-1, false, true});
  b.Layer("ls_flat", LayerType::kSoftmax, {"conv"}, SoftmaxParams{1, true, true});
  b.Layer("ls_flat2", LayerType::kSoftmax, {"conv"}, SoftmaxParams{2, true, true});
  Check(b.def(), {"ls_c", "ls_h", "ls_last", "ls_flat", "ls_flat2"});
}

// --- ChannelAffine and folding -----------------------------------------------------------------

TEST(NetworkLayersTest, ChannelAffineStandalone) {
  for (int64_t c : kChannelCounts) {
    SCOPED_TRACE("channels " + std::to_string(c));
    NetBuilder b({2, c, 7, 9});
    b.Affine("affine_input", "data");
    b.Pool("pool", "data", Pooling(PoolMethod::kMax, 3, 2, 1, true));
    b.Affine("bn", "pool");
    b.Affine("scale", "bn");  // merged with bn
    b.Conv("conv", "data", 20, 3, 1);
    b.Conv("conv_b", "conv", 16, 1);
    b.Affine("affine_shared", "conv");  // conv has two readers: not folded
    Check(b.def(), {"affine_input", "scale", "conv_b", "affine_shared"});
    Check(b.def(), {"affine_input", "scale", "conv", "affine_shared"});
    Network net(b.def());
    EXPECT_THAT(ErrorMessage([&] { net.OutputShape("bn"); }), HasSubstr("'scale'"));
  }
}

TEST(NetworkLayersTest, BatchNormFoldedIntoConvolution) {
  for (bool bias : {true, false}) {
    SCOPED_TRACE(bias ? "with bias" : "without bias");
    NetBuilder b({2, 3, 7, 9});
    ConvolutionParams p;
    p.out_channels = 20;
    p.kernel_h = p.kernel_w = 3;
    p.pad_top = p.pad_left = p.pad_bottom = p.pad_right = 1;
    p.has_bias = bias;
    b.Conv("conv1", "data", p);
    b.Affine("bn1", "conv1");
    b.Affine("scale1", "bn1");
    b.ReLU("relu1", "scale1");
    b.InnerProduct("fc", "relu1", 16, bias);
    b.Affine("fc_bn", "fc");
    const NetworkDef def = b.def();
    Network net(def);
    CheckOutputs(net, def, 2, {"scale1", "relu1", "fc_bn"});
    CheckOutputs(net, def, 2, {"relu1"});
    for (const std::string folded : {"conv1", "bn1"}) {
      const std::string message = ErrorMessage([&] {
        net.Forward(Tensor({1, 3, 7, 9}), {folded});
      });
      EXPECT_THAT(message, HasSubstr("'" + folded + "'"));
      EXPECT_THAT(message, HasSubstr("'scale1'"));
      EXPECT_THAT(ErrorMessage([&] { net.OutputShape(folded); }), HasSubstr("'scale1'"));
    }
    EXPECT_THAT(ErrorMessage([&] {
                  net.Forward(Tensor({1, 3, 7, 9}), {"fc"});
                }),
                HasSubstr("'fc_bn'"));
    bool listed = false;
    for (const LayerInfo& info : net.Layers()) {
      if (info.name == "conv1") {
        listed = true;
        EXPECT_EQ(info.folded_into, "scale1");
        EXPECT_EQ(info.shape, Shape({1, 20, 7, 9}));
      }
      if (info.name == "relu1") {
        EXPECT_EQ(info.folded_into, "");
      }
    }
    EXPECT_TRUE(listed);
    EXPECT_EQ(net.OutputShape("scale1"), Shape({1, 20, 7, 9}));
  }
}

// --- Pad ---------------------------------------------------------------------------------------

TEST(NetworkLayersTest, PadStandalone) {
  for (int64_t c : kChannelCounts) {
    SCOPED_TRACE("channels " + std::to_string(c));
    NetBuilder b({2, c, 7, 9});
    b.Pad("pad_zero", "data", {0, 0, 1, 2, 0, 0, 3, 1});
    b.Pad("pad_value", "data", {0, 0, 2, 0, 0, 0, 1, 3}, -0.75f);
    b.Conv("conv", "data", 20, 3, 1);
    b.Pad("pad_conv", "conv", {0, 0, 1, 1, 0, 0, 0, 2}, 1.5f);
    b.Pool("pool", "pad_zero", Pooling(PoolMethod::kMax, 3, 2, 0, false));
    b.Conv("conv_value", "pad_value", 16, 3);  // non-zero value: not folded
    Check(b.def(), {"pad_zero", "pad_value", "pad_conv", "pool", "conv_value"});
    Check(b.def(), {"pool", "conv_value"});
  }
}

TEST(NetworkLayersTest, ZeroPadFoldedIntoConvolution) {
  NetBuilder b({2, 16, 7, 9});
  b.Pad("pad", "data", {0, 0, 1, 2, 0, 0, 3, 0});
  b.Conv("conv", "pad", 20, 3, 1);  // pads add up with the convolution's own
  b.ReLU("relu", "conv");
  b.Pad("pad2", "relu", {0, 0, 0, 1, 0, 0, 1, 0});
  ConvolutionParams p;
  p.out_channels = 16;
  p.kernel_h = 3;
  p.kernel_w = 2;
  p.stride_h = p.stride_w = 2;
  b.Conv("conv2", "pad2", p);
  b.Affine("bn2", "conv2");
  const NetworkDef def = b.def();
  Network net(def);
  CheckOutputs(net, def, 2, {"conv", "relu", "bn2"});
  CheckOutputs(net, def, 2, {"bn2"});
  EXPECT_THAT(ErrorMessage([&] {
                net.Forward(Tensor({2, 16, 7, 9}), {"pad"});
              }),
              HasSubstr("'conv'"));
  EXPECT_THAT(ErrorMessage([&] {
                net.Forward(Tensor({2, 16, 7, 9}), {"pad2"});
              }),
              HasSubstr("'bn2'"));
  EXPECT_EQ(net.OutputShape("conv"), b.ShapeOf("conv"));
}

// --- Aliases and fusion ------------------------------------------------------------------------

TEST(NetworkLayersTest, DropoutAndIdentityAreAliases) {
  NetBuilder b({2, 16, 7, 9});
  b.Conv("conv", "data", 20, 3, 1);
  b.Layer("drop", LayerType::kDropout, {"conv"});
  b.ReLU("relu", "drop");
  b.Layer("id", LayerType::kIdentity, {"relu"});
  b.Layer("id2", LayerType::kIdentity, {"id"});
  b.Layer("id_input", LayerType::kIdentity, {"data"});
  b.Conv("conv2", "id2", 16, 1);
  const NetworkDef def = b.def();
  Network net(def);
  const auto out =
      CheckOutputs(net, def, 2, {"drop", "conv", "relu", "id", "id2", "conv2", "id_input"});
  EXPECT_EQ(out[0].values(), out[1].values());
  EXPECT_EQ(out[2].values(), out[3].values());
  CheckOutputs(net, def, 2, {"id2"});
  CheckOutputs(net, def, 2, {"conv2"});
  EXPECT_TRUE(net.HasLayer("drop"));
  EXPECT_EQ(net.OutputShape("id"), Shape({1, 20, 7, 9}));
  EXPECT_TRUE(net.ComesBefore("drop", "conv2"));
  EXPECT_FALSE(net.ComesBefore("conv2", "id"));
}

TEST(NetworkLayersTest, ConvolutionReLUFusion) {
  for (int64_t c : kChannelCounts) {
    SCOPED_TRACE("channels " + std::to_string(c));
    NetBuilder b({2, c, 7, 9});
    b.Conv("conv1", "data", c, 3, 1);
    b.ReLU("relu1", "conv1");
    b.Conv("conv2", "relu1", 20, 3, 1, 2);
    b.ReLU("relu2", "conv2", 0.1f);
    b.Conv("conv3", "relu2", 16, 1);
    b.Layer("relu6", LayerType::kClip, {"conv3"}, ClipParams{0.0f, 0.3f});
    b.InnerProduct("fc", "relu6", 12);
    b.ReLU("fc_relu", "fc");
    const NetworkDef def = b.def();
    Network net(def);
    CheckOutputs(net, def, 2,
                 {"conv1", "relu1", "conv2", "relu2", "conv3", "relu6", "fc", "fc_relu"});
    CheckOutputs(net, def, 2, {"relu1"});
    CheckOutputs(net, def, 2, {"relu2"});
    CheckOutputs(net, def, 2, {"fc_relu"});
    CheckOutputs(net, def, 2, {"relu6", "conv2"});
    CheckOutputs(net, def, 2, {"fc_relu", "relu1"});
  }
}

// Residual Adds the plan runs as a convolution's sum post-op (written over the other addend) and
// ones it must not: the addend read again later, the addend computed after the convolution (the
// downsample branch of ResNet's first block), the Add itself requested or filtered, the Add of a
// value with itself.
NetworkDef BottleneckNet(int64_t channels) {
  NetBuilder b({2, channels, 7, 9});
  b.Conv("stem", "data", 16, 3, 1);
  b.ReLU("stem_relu", "stem");
  b.Conv("a1", "stem_relu", 8, 1);
  b.ReLU("a1_relu", "a1");
  b.Conv("a2", "a1_relu", 16, 3, 1);
  b.Layer("add1", LayerType::kAdd, {"a2", "stem_relu"});  // identity shortcut
  b.ReLU("add1_relu", "add1");
  b.Conv("b1", "add1_relu", 8, 1);
  b.ReLU("b1_relu", "b1");
  b.Conv("b2", "b1_relu", 24, 3, 1, 2);
  b.Conv("down", "add1_relu", 24, 1, 0, 2);  // computed after b2: the sum goes into it
  b.Layer("add2", LayerType::kAdd, {"b2", "down"});
  b.ReLU("add2_relu", "add2");
  b.Conv("c1", "add2_relu", 24, 1);
  b.Layer("add3", LayerType::kAdd, {"add2_relu", "c1"});  // addend first, no ReLU after
  b.Conv("d1", "add3", 24, 1);
  b.Layer("add4", LayerType::kAdd, {"d1", "add3"});
  b.Conv("e1", "add3", 24, 1);  // reads add4's addend after add4: no fusion there
  b.Layer("cat", LayerType::kConcat, {"add4", "e1"}, ConcatParams{1});
  b.Conv("f1", "cat", 24, 1);
  b.Layer("add5", LayerType::kAdd, {"f1", "f1"});
  return b.def();
}

TEST(NetworkLayersTest, ResidualAddFusedIntoConvolution) {
  for (int64_t c : kChannelCounts) {
    SCOPED_TRACE("channels " + std::to_string(c));
    const NetworkDef def = BottleneckNet(c);
    Network net(def);
    for (int64_t batch : {1, 3}) {
      CheckOutputs(net, def, batch, {"add5"});
      CheckOutputs(net, def, batch, {"add2_relu", "add4"});
      CheckOutputs(net, def, batch, {"add1", "add5"});  // add1 requested: its ReLU stays apart
      CheckOutputs(net, def, batch, {"stem_relu", "a2", "add5"});
      CheckOutputs(net, def, batch, {"add5"}, {{"add1", {0, 3, 7}}, {"add3", {1, 2}}});
      CheckOutputs(net, def, batch, {"add5"}, {{"stem_relu", {4}}, {"down", {0, 5}}});
    }
  }
}

TEST(NetworkLayersTest, ActivationNotFusedWhenTheConvolutionHasOtherReaders) {
  NetBuilder b({2, 16, 7, 9});
  b.Conv("conv", "data", 20, 3, 1);
  b.ReLU("relu", "conv");
  b.Conv("side", "conv", 16, 1);  // reads the pre-activation values
  b.Layer("cat", LayerType::kConcat, {"relu", "side"}, ConcatParams{1});
  Check(b.def(), {"cat"});
  Check(b.def(), {"relu", "side"});
}

// --- Graphs ------------------------------------------------------------------------------------

NetworkDef TwoBranchNet(int64_t channels = 3) {
  NetBuilder b({2, channels, 7, 9});
  b.Conv("conv1", "data", 16, 3, 1);
  b.Affine("bn1", "conv1");
  b.ReLU("relu1", "bn1");
  b.Conv("b1_conv", "relu1", 20, 1);
  b.ReLU("b1_relu", "b1_conv");
  b.Pad("b2_pad", "relu1", {0, 0, 1, 1, 0, 0, 1, 1});
  b.Conv("b2_conv", "b2_pad", 12, 3);
  b.Pool("b3_pool", "relu1", Pooling(PoolMethod::kMax, 3, 1, 1, false));
  b.Layer("cat", LayerType::kConcat, {"b1_relu", "b2_conv", "b3_pool"}, ConcatParams{1});
  b.Conv("proj", "cat", 16, 1);
  b.Layer("res", LayerType::kAdd, {"proj", "relu1"});
  b.ReLU("res_relu", "res");
  b.Layer("norm", LayerType::kLRN, {"res_relu"}, LRNParams{5, 0.5f, 0.75f, 1.0f});
  b.Pool("pool", "norm", Pooling(PoolMethod::kAverage, 3, 2, 0, true, Divisor::kCaffe));
  b.Layer("drop", LayerType::kDropout, {"pool"});
  b.InnerProduct("fc", "drop", 10);
  b.Layer("prob", LayerType::kSoftmax, {"fc"}, SoftmaxParams{1, false});
  return b.def();
}

TEST(NetworkLayersTest, TwoBranchGraphWithConcatAndResidualAdd) {
  const NetworkDef def = TwoBranchNet();
  Network net(def);
  std::vector<std::string> all;
  for (const LayerDef& layer : def.layers) {
    if (layer.name != "conv1" && layer.name != "b2_pad") all.push_back(layer.name);
  }
  CheckOutputs(net, def, 2, all);
  CheckOutputs(net, def, 2, {"prob"});
  CheckOutputs(net, def, 2, {"cat", "res_relu"});
  CheckOutputs(net, def, 2, {"b1_relu", "pool"});
  std::vector<std::string> reversed(all.rbegin(), all.rend());
  CheckOutputs(net, def, 2, reversed);
  CheckOutputs(net, def, 2, {"data", "prob", "data"});
}

// --- Channel zeroing ---------------------------------------------------------------------------

void ExpectChannelsZero(const Tensor& t, const std::vector<int64_t>& channels) {
  const int64_t n = t.dim(0), c = t.dim(1), spatial = t.size() / (n * c);
  for (int64_t b = 0; b < n; ++b) {
    for (int64_t ch : channels) {
      for (int64_t s = 0; s < spatial; ++s) {
        ASSERT_EQ(t.data()[(b * c + ch) * spatial + s], 0.0f) << "channel " << ch;
      }
    }
  }
}

TEST(NetworkLayersTest, ChannelZeroing) {
  const NetworkDef def = TwoBranchNet(16);
  Network net(def);
  const std::vector<ChannelZeroing> zeroings = {{"relu1", {0, 5, 15}}, {"cat", {3, 19, 20, 47}}};
  const auto out = CheckOutputs(net, def, 2, {"relu1", "cat", "res", "prob"}, zeroings);
  ExpectChannelsZero(out[0], {0, 5, 15});
  ExpectChannelsZero(out[1], {3, 19, 20, 47});
  // Consumers see the zeros: the reference applies them too, so compare against it without.
  const auto plain = CheckOutputs(net, def, 2, {"res"});
  double diff = 0.0;
  for (int64_t i = 0; i < plain[0].size(); ++i) {
    diff = std::max<double>(diff, std::fabs(plain[0].data()[i] - out[2].data()[i]));
  }
  EXPECT_GT(diff, 1e-3);
  // Zeroing only a layer upstream of the requested output.
  CheckOutputs(net, def, 2, {"prob"}, {{"b1_conv", {1, 2}}});
  CheckOutputs(net, def, 2, {"b1_conv", "cat"}, {{"b1_conv", {1, 2}}});
  // Zeroing a layer that is not computed for the requested outputs is harmless.
  CheckOutputs(net, def, 2, {"relu1"}, {{"prob", {1}}});
}

TEST(NetworkLayersTest, ChannelZeroingOfFusedConvolutionReLU) {
  for (int64_t c : kChannelCounts) {
    SCOPED_TRACE("channels " + std::to_string(c));
    NetBuilder b({2, c, 7, 9});
    b.Conv("conv1", "data", 20, 3, 1);
    b.ReLU("relu1", "conv1", 0.2f);
    b.Conv("conv2", "relu1", c, 3, 1);
    b.ReLU("relu2", "conv2");
    const NetworkDef def = b.def();
    Network net(def);
    const std::vector<int64_t> channels = {0, 7, 19};
    auto out = CheckOutputs(net, def, 2, {"relu2"}, {{"relu1", channels}});
    out = CheckOutputs(net, def, 2, {"relu1", "relu2"}, {{"relu1", channels}});
    ExpectChannelsZero(out[0], channels);
    // Zeroing the convolution itself (the ReLU then runs on the zeroed values).
    out = CheckOutputs(net, def, 2, {"relu1", "conv2"}, {{"conv1", channels}});
    ExpectChannelsZero(out[0], channels);
    // Both layers of the second pair.
    out = CheckOutputs(net, def, 2, {"relu2"}, {{"conv2", {0}}, {"relu2", {c - 1}}});
    ExpectChannelsZero(out[0], {0, c - 1});
  }
}

TEST(NetworkLayersTest, ChannelZeroingEdgeCases) {
  const NetworkDef def = TwoBranchNet();
  Network net(def);
  Rng rng(3);
  const Tensor input = RandomTensor({2, 3, 7, 9}, rng);
  const auto plain = net.Forward(input, {"res_relu", "prob"});
  const auto empty = net.Forward(input, {"res_relu", "prob"}, {{"relu1", {}}});
  EXPECT_EQ(plain[0].values(), empty[0].values());
  EXPECT_EQ(plain[1].values(), empty[1].values());
  const auto all = net.Forward(input, {"relu1"},
                               {{"relu1", {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15}}});
  for (float v : all[0].values()) ASSERT_EQ(v, 0.0f);

  std::string message = ErrorMessage([&] { net.Forward(input, {"prob"}, {{"relu1", {16}}}); });
  EXPECT_THAT(message, HasSubstr("'relu1'"));
  EXPECT_THAT(message, HasSubstr("16"));
  message = ErrorMessage([&] { net.Forward(input, {"prob"}, {{"relu1", {-1}}}); });
  EXPECT_THAT(message, HasSubstr("'relu1'"));
  message = ErrorMessage([&] { net.Forward(input, {"prob"}, {{"no_such_layer", {0}}}); });
  EXPECT_THAT(message, HasSubstr("'no_such_layer'"));
  message = ErrorMessage([&] { net.Forward(input, {"prob"}, {{"conv1", {0}}}); });
  EXPECT_THAT(message, HasSubstr("'bn1'"));
  // The failed calls left the network usable.
  const auto again = net.Forward(input, {"res_relu", "prob"});
  EXPECT_EQ(plain[0].values(), again[0].values());
}

// Flatten aliases its producer's buffer: zeroing it must not clobber the producer's other reader.
TEST(NetworkLayersTest, ChannelZeroingOfAnAliasingFlatten) {
  NetBuilder b({2, 16, 7, 9});
  b.Conv("conv", "data", 20, 3, 1);
  b.Layer("flat", LayerType::kFlatten, {"conv"}, FlattenParams{1});
  b.ReLU("relu", "conv", 0.5f);
  b.Layer("flat_relu", LayerType::kFlatten, {"relu"}, FlattenParams{1});
  b.Layer("cat", LayerType::kConcat, {"flat", "flat_relu"}, ConcatParams{1});
  const NetworkDef def = b.def();
  Network net(def);
  const std::vector<int64_t> features = {0, 62, 63, 1000, 1259};
  auto out = CheckOutputs(net, def, 2, {"flat", "relu", "cat"}, {{"flat", features}});
  ExpectChannelsZero(out[0], features);
  CheckOutputs(net, def, 2, {"cat"}, {{"flat", features}, {"flat_relu", {5}}});
  CheckOutputs(net, def, 2, {"cat"}, {{"conv", {19}}, {"flat_relu", {5}}});
}

// --- A MobileNet-style block --------------------------------------------------------------------

TEST(NetworkLayersTest, MobileNetStyleBlock) {
  NetBuilder b({2, 3, 15, 13});
  b.Conv("conv1", "data", 16, 3, 1, 2);
  b.Affine("conv1_bn", "conv1");
  b.Layer("conv1_relu", LayerType::kClip, {"conv1_bn"}, ClipParams{0.0f, 6.0f});
  ConvolutionParams dw;
  dw.out_channels = 16;
  dw.kernel_h = dw.kernel_w = 3;
  dw.pad_top = dw.pad_left = dw.pad_bottom = dw.pad_right = 1;
  dw.groups = 16;
  dw.has_bias = false;
  b.Conv("dw", "conv1_relu", dw);
  b.Affine("dw_bn", "dw");
  b.Layer("dw_relu", LayerType::kClip, {"dw_bn"}, ClipParams{0.0f, 6.0f});
  ConvolutionParams pw;
  pw.out_channels = 24;
  pw.has_bias = false;
  b.Conv("pw", "dw_relu", pw);
  b.Affine("pw_bn", "pw");
  b.Layer("pw_relu", LayerType::kClip, {"pw_bn"}, ClipParams{0.0f, 6.0f});
  PoolingParams global = Pooling(PoolMethod::kAverage, 1, 1, 0, false);
  global.global = true;
  b.Pool("gap", "pw_relu", global);
  b.Layer("flat", LayerType::kFlatten, {"gap"}, FlattenParams{1});
  b.InnerProduct("logits", "flat", 10);
  b.Layer("prob", LayerType::kSoftmax, {"logits"}, SoftmaxParams{1, false});
  const NetworkDef def = b.def();
  Network net(def);
  CheckOutputs(net, def, 2, {"conv1_relu", "dw_bn", "dw_relu", "pw_relu", "gap", "prob"});
  CheckOutputs(net, def, 1, {"prob"});
  CheckOutputs(net, def, 5, {"pw_relu"}, {{"dw_relu", {0, 15}}});
  EXPECT_THAT(ErrorMessage([&] { net.OutputShape("dw"); }), HasSubstr("'dw_bn'"));
}

// --- Batches, caching, errors ------------------------------------------------------------------

TEST(NetworkLayersTest, BatchSizesOneTwoFive) {
  const NetworkDef def = TwoBranchNet(20);
  Network net(def);
  for (int64_t batch : {1, 2, 5, 1, 5}) {
    SCOPED_TRACE("batch " + std::to_string(batch));
    CheckOutputs(net, def, batch, {"relu1", "cat", "prob"}, {}, 100 + batch);
    CheckOutputs(net, def, batch, {"prob"}, {{"b1_relu", {3}}}, 200 + batch);
  }
  // Image k of a batch gives the same result as image k alone.
  Rng rng(5);
  const Tensor batch5 = RandomTensor({5, 20, 7, 9}, rng);
  const auto out5 = net.Forward(batch5, {"res_relu", "prob"});
  for (int64_t k = 0; k < 5; ++k) {
    const int64_t per = batch5.size() / 5;
    Tensor one({1, 20, 7, 9},
               std::vector<float>(batch5.data() + k * per, batch5.data() + (k + 1) * per));
    const auto out1 = net.Forward(one, {"res_relu", "prob"});
    for (size_t o = 0; o < out1.size(); ++o) {
      const int64_t n = out1[o].size();
      Tensor slice(out1[o].shape(),
                   std::vector<float>(out5[o].data() + k * n, out5[o].data() + (k + 1) * n));
      ExpectMatches(slice, out1[o], "image " + std::to_string(k) + " output " + std::to_string(o));
    }
  }
}

TEST(NetworkLayersTest, RepeatedForwardCallsAreIdentical) {
  const NetworkDef def = TwoBranchNet(16);
  Network net(def);
  Rng rng(9);
  const Tensor a = RandomTensor({2, 16, 7, 9}, rng);
  const Tensor b = RandomTensor({2, 16, 7, 9}, rng);
  const auto first = net.Forward(a, {"cat", "prob"});
  const auto other = net.Forward(b, {"cat", "prob"});  // same plan, different data
  const auto other_plan = net.Forward(a, {"res_relu"}, {{"relu1", {1}}});
  const auto second = net.Forward(a, {"cat", "prob"});
  ASSERT_EQ(first.size(), second.size());
  for (size_t k = 0; k < first.size(); ++k) EXPECT_EQ(first[k].values(), second[k].values());
  EXPECT_NE(first[0].values(), other[0].values());
  const auto other_plan_again = net.Forward(a, {"res_relu"}, {{"relu1", {1}}});
  EXPECT_EQ(other_plan[0].values(), other_plan_again[0].values());
  const auto b_again = net.Forward(b, {"cat", "prob"});
  EXPECT_EQ(other[1].values(), b_again[1].values());
}

TEST(NetworkLayersTest, UnknownLayerNameIsAnError) {
  const NetworkDef def = TwoBranchNet();
  Network net(def);
  const Tensor input({2, 3, 7, 9});
  EXPECT_THAT(ErrorMessage([&] { net.Forward(input, {"prob", "conv9"}); }), HasSubstr("'conv9'"));
  EXPECT_THAT(ErrorMessage([&] { net.OutputShape("conv9"); }), HasSubstr("'conv9'"));
  EXPECT_FALSE(net.HasLayer("conv9"));
  EXPECT_TRUE(net.HasLayer("data"));
  ErrorMessage([&] { net.Forward(input, {}); });
}

TEST(NetworkLayersTest, WrongInputShapeIsAnError) {
  const NetworkDef def = TwoBranchNet();
  Network net(def);
  for (const Shape& shape : {Shape{2, 4, 7, 9}, Shape{2, 3, 9, 7}, Shape{3, 7, 9},
                             Shape{1, 2, 3, 7, 9}, Shape{0, 3, 7, 9}}) {
    SCOPED_TRACE(ShapeToString(shape));
    EXPECT_THAT(ErrorMessage([&] { net.Forward(Tensor(shape), {"prob"}); }),
                HasSubstr(ShapeToString(shape)));
  }
  EXPECT_EQ(net.input_shape(), Shape({3, 7, 9}));
}

TEST(NetworkLayersTest, InvalidDefinitionsAreErrors) {
  {
    NetBuilder b({1, 3, 7, 9});
    b.Conv("conv", "data", 16, 3);
    NetworkDef def = b.def();
    def.layers[0].inputs = {"missing"};
    EXPECT_THAT(ErrorMessage([&] { Network net(def); }), HasSubstr("'missing'"));
  }
  {
    NetBuilder b({1, 3, 7, 9});
    b.Conv("conv", "data", 16, 3);
    NetworkDef def = b.def();
    std::get<ConvolutionParams>(def.layers[0].params).kernel_h = 9;
    EXPECT_THAT(ErrorMessage([&] { Network net(def); }), HasSubstr("'conv'"));
  }
}

// A longer chain requesting every layer at once and only the last one: checks that buffer reuse
// never overwrites a value that is still needed.
TEST(NetworkLayersTest, LongChainBufferReuse) {
  NetBuilder b({2, 3, 15, 13});
  std::string x = b.Conv("c0", "data", 16, 3, 1);
  std::string skip = x;
  for (int i = 1; i <= 6; ++i) {
    const std::string s = std::to_string(i);
    x = b.Conv("c" + s, x, i % 2 ? 20 : 16, 3, 1);
    x = b.ReLU("r" + s, x);
    if (i % 2 == 0) {
      x = b.Layer("add" + s, LayerType::kAdd, {x, skip});
      skip = x;
    }
    if (i == 3) x = b.Pool("p" + s, x, Pooling(PoolMethod::kMax, 3, 2, 1, true));
    if (i == 3) skip = b.Pool("ps" + s, skip, Pooling(PoolMethod::kAverage, 3, 2, 1, true));
  }
  std::vector<std::string> all;
  for (const LayerDef& layer : b.def().layers) all.push_back(layer.name);
  Network net(b.def());
  CheckOutputs(net, b.def(), 2, all);
  CheckOutputs(net, b.def(), 2, {x});
  CheckOutputs(net, b.def(), 3, {"r2", x, "c0"});
}

TEST(NetworkLayersTest, NumThreadsOption) {
  const NetworkDef def = TwoBranchNet();
  Network one(def, NetworkOptions{1});
  Network two(def, NetworkOptions{2});
  Rng rng(1);
  const Tensor input = RandomTensor({2, 3, 7, 9}, rng);
  ExpectMatches(one.Forward(input, {"prob"})[0], two.Forward(input, {"prob"})[0], "threads");
}

// The thread count applies to the library's own work only: an embedding program's OpenMP
// setting is the same after a Forward as before.
TEST(NetworkLayersTest, NumThreadsLeavesTheCallersSettingAlone) {
  const int before = omp_get_max_threads();
  omp_set_num_threads(3);
  const NetworkDef def = TwoBranchNet();
  Rng rng(1);
  const Tensor input = RandomTensor({2, 3, 7, 9}, rng);
  Network one(def, NetworkOptions{1});
  one.Forward(input, {"prob"});
  EXPECT_EQ(omp_get_max_threads(), 3);
  Network all(def, NetworkOptions{0});
  all.Forward(input, {"prob"});
  EXPECT_EQ(omp_get_max_threads(), 3);
  omp_set_num_threads(before);
}

}  // namespace
}  // namespace vprfilter
