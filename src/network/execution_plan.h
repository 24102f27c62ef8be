#pragma once

// Internal: oneDNN primitives and memory for one batch size, one set of requested outputs and one
// set of layers whose outputs get channels zeroed.

#include <functional>
#include <memory>
#include <unordered_map>
#include <vector>

#include <dnnl.hpp>

#include "exec_graph.h"
#include "vprfilter/network/network.h"

namespace vprfilter::internal {

class ExecutionPlan {
 public:
  // output_nodes / zeroing_nodes: indices into graph.nodes (-1 = the network input, allowed as an
  // output only). Only the layers needed for the outputs are computed. `precision`: of the
  // convolutions, inner products and matrix products (their outputs are f32 either way).
  ExecutionPlan(const ExecGraph& graph, int64_t batch, const std::vector<int>& output_nodes,
                const std::vector<int>& zeroing_nodes, const dnnl::engine& engine,
                ComputePrecision precision = ComputePrecision::kFloat32);

  // input: batch x C x H x W in C order. outputs[k]: room for output k in C order.
  // masks[k]: one multiplier per channel of zeroing node k (0 removes it, 1 keeps it); T x C values
  // for a token tensor N x T x C.
  void Run(dnnl::stream& stream, const float* input, const std::vector<float*>& outputs,
           const std::vector<std::vector<float>>& masks);

  // Bytes of activation memory held by the plan (reused buffers, without weights).
  size_t activation_bytes() const { return activation_bytes_; }

 private:
  struct Value {
    dnnl::memory::desc md;
    int buffer = -1;  // -1 = the caller's input
  };
  struct Step {
    dnnl::primitive primitive;                                           // empty if `custom` is set
    std::function<void(std::unordered_map<int, dnnl::memory>&)> custom;  // ops oneDNN lacks
    std::unordered_map<int, dnnl::memory> args;   // fixed memories (weights, masks, outputs)
    std::vector<std::pair<int, int>> value_args;  // (DNNL_ARG_*, value id), bound after planning
  };

  class Builder;
  friend class Builder;

  const dnnl::engine engine_;
  std::vector<Value> values_;
  std::vector<Step> steps_;
  std::vector<std::shared_ptr<float>> buffers_;
  std::vector<dnnl::memory> value_memories_;
  std::vector<dnnl::memory> input_memories_;  // the caller's input and views of it
  std::vector<dnnl::memory> output_memories_;
  // Channel slices of output k (a concatenation written part by part): (view, k).
  std::vector<std::pair<dnnl::memory, size_t>> output_views_;
  std::vector<dnnl::memory> mask_memories_;
  dnnl::memory scratchpad_;
  size_t activation_bytes_ = 0;
};

}  // namespace vprfilter::internal
