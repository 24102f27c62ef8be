#pragma once

// Small Caffe networks with random weights and the exactness comparison, shared by the search
// tests.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <random>
#include <string>

#include "test_support.h"
#include "vprfilter/calibration/filter_search.h"
#include "vprfilter/importers/caffe_importer.h"
#include "vprfilter/network/network.h"
#include "vprfilter/network/random_weights.h"

namespace vprfilter::testing {

constexpr const char* kHeader = R"(name: "small"
input: "data"
input_dim: 1
input_dim: 3
input_dim: 35
input_dim: 35
layer { name: "conv1" type: "Convolution" bottom: "data" top: "conv1"
        convolution_param { num_output: 24 kernel_size: 3 stride: 1 } }
layer { name: "relu1" type: "ReLU" bottom: "conv1" top: "conv1" }
)";

// relu1 -> pool -> LRN -> conv (the HybridNet relu2 -> relu5 structure, small).
constexpr const char* kWithLrn = R"(
layer { name: "pool1" type: "Pooling" bottom: "conv1" top: "pool1"
        pooling_param { pool: MAX kernel_size: 3 stride: 2 } }
layer { name: "norm1" type: "LRN" bottom: "pool1" top: "norm1"
        lrn_param { local_size: 5 alpha: 0.5 beta: 0.75 k: 1 } }
layer { name: "conv2" type: "Convolution" bottom: "norm1" top: "conv2"
        convolution_param { num_output: 20 kernel_size: 3 pad: 1 } }
layer { name: "relu2" type: "ReLU" bottom: "conv2" top: "conv2" }
layer { name: "conv3" type: "Convolution" bottom: "conv2" top: "conv3"
        convolution_param { num_output: 16 kernel_size: 3 pad: 1 group: 2 } }
layer { name: "relu3" type: "ReLU" bottom: "conv3" top: "conv3" }
layer { name: "fc4" type: "InnerProduct" bottom: "conv3" top: "fc4"
        inner_product_param { num_output: 30 } }
layer { name: "relu4" type: "ReLU" bottom: "fc4" top: "fc4" }
)";

// relu1 -> grouped strided conv directly (no chain), and a fire-like concat later.
constexpr const char* kFire = R"(
layer { name: "conv2" type: "Convolution" bottom: "conv1" top: "conv2"
        convolution_param { num_output: 12 kernel_size: 3 stride: 2 group: 4 } }
layer { name: "relu2" type: "ReLU" bottom: "conv2" top: "conv2" }
layer { name: "e1" type: "Convolution" bottom: "conv2" top: "e1"
        convolution_param { num_output: 8 kernel_size: 1 } }
layer { name: "relu_e1" type: "ReLU" bottom: "e1" top: "e1" }
layer { name: "e3" type: "Convolution" bottom: "conv2" top: "e3"
        convolution_param { num_output: 8 kernel_size: 3 pad: 1 } }
layer { name: "relu_e3" type: "ReLU" bottom: "e3" top: "e3" }
layer { name: "concat" type: "Concat" bottom: "e1" bottom: "e3" top: "concat" }
layer { name: "conv4" type: "Convolution" bottom: "concat" top: "conv4"
        convolution_param { num_output: 10 kernel_size: 3 } }
layer { name: "relu4" type: "ReLU" bottom: "conv4" top: "conv4" }
)";

inline Network SmallNetwork(const TempDir& tmp, const std::string& body, uint64_t seed,
                            NetworkOptions options = {}) {
  const std::string path = (tmp / "small.prototxt").string();
  std::ofstream(path) << kHeader << body;
  NetworkDef def = ImportCaffePrototxt(path);
  FillRandomWeights(def, seed);
  return Network(std::move(def), options);
}

inline Tensor RandomImages(int64_t n, int64_t size, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  Tensor t({n, 3, size, size});
  for (float& v : t.values()) v = u(rng);
  return t;
}

inline void ExpectSameSearch(const SetResult& fast, const SetResult& naive) {
  auto close = [](double a, double b) {
    return std::abs(a - b) <= 1e-4 * std::max({1.0, std::abs(a), std::abs(b)});
  };
  EXPECT_TRUE(close(fast.objective_unfiltered, naive.objective_unfiltered))
      << fast.objective_unfiltered << " vs " << naive.objective_unfiltered;
  ASSERT_EQ(fast.curve.size(), naive.curve.size());
  for (size_t k = 0; k < fast.curve.size(); ++k) {
    EXPECT_TRUE(close(fast.curve[k].objective, naive.curve[k].objective)) << "iteration " << k;
    EXPECT_TRUE(close(fast.curve[k].best_single, naive.curve[k].best_single)) << "iteration " << k;
    EXPECT_TRUE(close(fast.curve[k].positive_distance, naive.curve[k].positive_distance));
    EXPECT_TRUE(close(fast.curve[k].negative_distance, naive.curve[k].negative_distance));
    EXPECT_EQ(fast.curve[k].num_removed, naive.curve[k].num_removed);
  }
  // The selection: the same, unless the best scores of two iterations are a near tie (then either
  // iteration is acceptable, and the shorter selection is a prefix of the longer).
  if (fast.best_iteration != naive.best_iteration) {
    const auto& a = naive.curve[fast.best_iteration];
    const auto& b = naive.curve[naive.best_iteration];
    EXPECT_TRUE(close(a.objective, b.objective) || close(a.best_single, b.best_single))
        << "best iterations " << fast.best_iteration << " and " << naive.best_iteration
        << " are not a near tie";
    const auto& shorter = fast.selected_channels.size() < naive.selected_channels.size()
                              ? fast.selected_channels
                              : naive.selected_channels;
    const auto& longer =
        &shorter == &fast.selected_channels ? naive.selected_channels : fast.selected_channels;
    EXPECT_TRUE(std::equal(shorter.begin(), shorter.end(), longer.begin()));
  } else {
    EXPECT_EQ(fast.selected_channels, naive.selected_channels);
  }
}

}  // namespace vprfilter::testing
