// Our forward pass on an ONNX model, timed the way bench/ort_forward.js times ONNX Runtime's (issue
// 11, item 4): a fixed random batch, two warm-up passes, then the best of `repeats` passes to
// `layer`. Prints one line: "<images per second>". Run by bench/ort_compare.sh, which alternates
// it with ONNX Runtime.
//
//   onnx_forward_bench MODEL.onnx LAYER [batch 16] [threads 2] [repeats 5] [precision f32|bf16]
//
// precision: NetworkOptions::precision (docs/benchmarks.md, "bf16 mode").

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>

#include "vprfilter/core/error.h"
#include "vprfilter/model/model.h"

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr,
                 "usage: onnx_forward_bench MODEL.onnx LAYER [batch] [threads] [repeats] "
                 "[f32|bf16]\n");
    return 2;
  }
  const std::string layer = argv[2];
  const int64_t batch = argc > 3 ? std::atoll(argv[3]) : 16;
  const int threads = argc > 4 ? std::atoi(argv[4]) : 2;
  const int repeats = argc > 5 ? std::atoi(argv[5]) : 5;
  try {
    vprfilter::ModelSource source;
    source.model = argv[1];
    vprfilter::NetworkOptions options;
    options.num_threads = threads;
    if (argc > 6) options.precision = vprfilter::ComputePrecisionFromString(argv[6]);
    const vprfilter::Model model = vprfilter::LoadModel(source, options);
    vprfilter::Shape shape = model.network->input_shape();  // C x H x W of one image
    vprfilter::Tensor input({batch, shape[0], shape[1], shape[2]});
    std::mt19937 rng(1);
    std::uniform_real_distribution<float> value(0.0f, 1.0f);
    for (int64_t i = 0; i < input.size(); ++i) input.data()[i] = value(rng);
    for (int i = 0; i < 2; ++i) model.network->Forward(input, {layer});
    double best = 1e30;
    for (int i = 0; i < repeats; ++i) {
      const auto start = std::chrono::steady_clock::now();
      model.network->Forward(input, {layer});
      best = std::min(
          best, std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    }
    std::printf("%.2f\n", static_cast<double>(batch) / best);
  } catch (const vprfilter::Error& e) {
    std::fprintf(stderr, "onnx_forward_bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
