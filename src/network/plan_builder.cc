// The walk over the graph that builds an ExecutionPlan: which nodes are needed, concatenations
// kept in parts, fused activations, filter masks, outputs, then the buffers.

#include "plan_builder.h"

#include <cstdlib>
#include <functional>

#include "vprfilter/core/error.h"

namespace vprfilter::internal {
namespace {

std::shared_ptr<float> AllocateFloats(size_t bytes) {
  const size_t rounded = (std::max<size_t>(bytes, 64) + 63) / 64 * 64;
  void* p = std::aligned_alloc(64, rounded);
  if (p == nullptr) throw Error("out of memory allocating " + std::to_string(bytes) + " bytes");
  return std::shared_ptr<float>(static_cast<float*>(p), std::free);
}

}  // namespace

bool ExecutionPlan::Builder::FusedActivation(const LayerDef& node, dnnl::post_ops& ops) {
  if (node.type == LayerType::kReLU) {
    ops.append_eltwise(1.0f, dnnl::algorithm::eltwise_relu,
                       std::get<ReLUParams>(node.params).negative_slope, 0.0f);
    return true;
  }
  if (node.type == LayerType::kClip) {
    const auto& p = std::get<ClipParams>(node.params);
    ops.append_eltwise(1.0f, dnnl::algorithm::eltwise_clip, p.min, p.max);
    return true;
  }
  dnnl::algorithm alg;
  float alpha, beta;
  if (node.type == LayerType::kUnary &&
      EltwiseOf(std::get<UnaryParams>(node.params).op, alg, alpha, beta)) {
    ops.append_eltwise(1.0f, alg, alpha, beta);  // GELU after a transformer's first MLP product
    return true;
  }
  return false;
}

int ExecutionPlan::Builder::Layer(int node_index, const std::vector<int>& inputs,
                                  const dnnl::post_ops& fused, int sum_into) {
  const LayerDef& node = graph_.nodes[node_index];
  const Dims out_dims = WithBatch(graph_.shapes[node_index], batch_);
  switch (node.type) {
    case LayerType::kConvolution:
      return Convolution(node, inputs[0], out_dims, fused, sum_into);
    case LayerType::kInnerProduct:
      return InnerProduct(node, inputs[0], out_dims, fused);
    case LayerType::kPooling:
      return Pooling(node, inputs[0], out_dims);
    case LayerType::kReLU:
      return Eltwise(dnnl::algorithm::eltwise_relu,
                     std::get<ReLUParams>(node.params).negative_slope, 0.0f, inputs[0]);
    case LayerType::kClip: {
      const auto& p = std::get<ClipParams>(node.params);
      return Eltwise(dnnl::algorithm::eltwise_clip, p.min, p.max, inputs[0]);
    }
    case LayerType::kLRN:
      return Lrn(node, inputs[0]);
    case LayerType::kFlatten:
    case LayerType::kReshape:
      return Reshaped(inputs[0], out_dims);
    case LayerType::kConcat:
      return Concat(node, inputs, out_dims);
    case LayerType::kAdd:
      return Sum(inputs);
    case LayerType::kChannelAffine:
      return ChannelAffine(node, inputs[0], out_dims);
    case LayerType::kSoftmax:
      return Softmax(node, inputs[0], out_dims);
    case LayerType::kPad:
      return Pad(node, inputs[0], out_dims);
    case LayerType::kMatMul:
      return MatMul(node, inputs, out_dims, fused);
    case LayerType::kLayerNorm:
      return LayerNorm(node, inputs[0], out_dims);
    case LayerType::kUnary:
      return Unary(node, inputs[0]);
    case LayerType::kBinary:
      return BroadcastBinary(node, inputs, out_dims);
    case LayerType::kTranspose:
      return Transpose(node, inputs[0], out_dims);
    case LayerType::kConstant:
      return Constant(node, out_dims);
    case LayerType::kReduce:
      return Reduce(node, inputs[0], out_dims);
    case LayerType::kSlice:
      return Slice(node, inputs[0], out_dims);
    case LayerType::kDropout:
    case LayerType::kIdentity:
      break;  // removed by BuildExecGraph
  }
  throw Error("layer '" + node.name + "' of type '" + node.source_type + "' cannot be executed");
}

void ExecutionPlan::Builder::Build(const std::vector<int>& output_nodes,
                                   const std::vector<int>& zeroing_nodes) {
  const int n = static_cast<int>(graph_.nodes.size());
  // Only the ancestors of the requested outputs are computed.
  std::vector<bool> needed(n, false);
  for (int o : output_nodes) {
    if (o >= 0) needed[o] = true;
  }
  for (int i = n - 1; i >= 0; --i) {
    if (!needed[i]) continue;
    for (const std::string& in : graph_.nodes[i].inputs) {
      const int p = graph_.InputNode(in);
      if (p >= 0) needed[p] = true;
    }
  }
  std::vector<int> uses(n + 1, 0);  // uses[i + 1]: readers of node i (index 0 = the input)
  std::vector<std::vector<int>> needed_consumers(n);
  for (int i = 0; i < n; ++i) {
    if (!needed[i]) continue;
    for (const std::string& in : graph_.nodes[i].inputs) {
      const int p = graph_.InputNode(in);
      ++uses[p + 1];
      if (p >= 0) needed_consumers[p].push_back(i);
    }
  }
  const std::set<int> outputs(output_nodes.begin(), output_nodes.end());
  const std::set<int> zeroed(zeroing_nodes.begin(), zeroing_nodes.end());

  // Concatenations along channels whose readers all work per part (convolutions of one group,
  // through pooling) are never copied into one tensor: a fire module's expand convolutions feed
  // the next squeeze convolution directly (memory-bound copies of the largest tensors saved).
  // A requested one is copied into the caller's output part by part; a filtered one must exist
  // whole.
  std::vector<int> readers_take_parts(n, -1);  // memo: -1 unknown, 0 no, 1 yes
  std::function<bool(int)> readers_take = [&](int i) {
    if (readers_take_parts[i] >= 0) return readers_take_parts[i] == 1;
    bool ok = !needed_consumers[i].empty();
    for (int c : needed_consumers[i]) {
      const LayerDef& reader = graph_.nodes[c];
      if (reader.type == LayerType::kConvolution) {
        ok = ok && std::get<ConvolutionParams>(reader.params).groups == 1;
      } else if (reader.type == LayerType::kPooling) {
        ok = ok && !outputs.count(c) && !zeroed.count(c) && readers_take(c);
      } else {
        ok = false;
      }
    }
    readers_take_parts[i] = ok ? 1 : 0;
    return ok;
  };
  auto kept_in_parts = [&](int i) {
    const LayerDef& node = graph_.nodes[i];
    if (zeroed.count(i) || graph_.shapes[i].size() != 4) return false;
    if (node.type == LayerType::kConcat) {
      const int64_t axis = std::get<ConcatParams>(node.params).axis;
      const bool only_requested = needed_consumers[i].empty() && outputs.count(i);
      return (axis == 1 || axis == -3) && (only_requested || readers_take(i));
    }
    return false;
  };
  std::vector<std::vector<Part>> parts_of(n + 1);  // index i + 1: node i kept in parts

  // Steps that copy a value into the caller's output buffer, or zero masked channels in place.
  auto emit_output = [&](int node, int value) {
    for (size_t k = 0; k < output_nodes.size(); ++k) {
      if (output_nodes[k] != node) continue;
      const memory::desc plain = PlainDesc(plan_.values_[value].md.dims());
      dnnl::reorder::primitive_desc pd(plan_.engine_, plan_.values_[value].md, plan_.engine_, plain,
                                       Attr());
      Step& step = AddStep(dnnl::reorder(pd), pd.scratchpad_desc().get_size());
      step.value_args = {{DNNL_ARG_FROM, value}};
      step.args[DNNL_ARG_TO] = plan_.output_memories_[k];
    }
  };
  // A requested concatenation kept in parts: each part copied into its channels of the output.
  auto emit_output_parts = [&](int node, const std::vector<Part>& parts) {
    for (size_t k = 0; k < output_nodes.size(); ++k) {
      if (output_nodes[k] != node) continue;
      const memory::desc whole = plan_.output_memories_[k].get_desc();
      int64_t offset = 0;
      for (const Part& part : parts) {
        const memory::desc slice =
            whole.submemory_desc(plan_.values_[part.value].md.dims(), {0, offset, 0, 0});
        offset += part.channels;
        dnnl::reorder::primitive_desc pd(plan_.engine_, plan_.values_[part.value].md, plan_.engine_,
                                         slice, Attr());
        plan_.output_views_.emplace_back(memory(slice, plan_.engine_, nullptr), k);
        Step& step = AddStep(dnnl::reorder(pd), pd.scratchpad_desc().get_size());
        step.value_args = {{DNNL_ARG_FROM, part.value}};
        step.args[DNNL_ARG_TO] = plan_.output_views_.back().first;
      }
    }
  };
  for (int o : output_nodes) {
    const Shape& s = o < 0 ? graph_.input_shape : graph_.shapes[o];
    plan_.output_memories_.emplace_back(PlainDesc(WithBatch(s, batch_)), plan_.engine_,
                                        static_cast<void*>(nullptr));
  }
  for (int z : zeroing_nodes) {
    // A token tensor (N x T x C) is masked per token and channel (1 x T x C: the prefix tokens may
    // keep their channels), the others per channel (1 x C x 1 x 1).
    const Shape& s = graph_.shapes[z];
    const memory::desc mask =
        s.size() == 3 ? PlainDesc({1, s[1], s[2]}) : ChannelDesc(s[1], s.size());
    plan_.mask_memories_.emplace_back(mask, plan_.engine_);
  }

  const Dims input_dims = WithBatch(graph_.input_shape, batch_);
  std::vector<int> value_of(n + 1, -1);  // value id of node i at index i + 1
  value_of[0] = NewValue(PlainDesc(input_dims), -1);
  emit_output(-1, value_of[0]);

  std::vector<bool> fused_away(n, false);
  for (int i = 0; i < n; ++i) {
    if (!needed[i] || fused_away[i]) continue;
    const LayerDef& node = graph_.nodes[i];
    std::vector<int> inputs;  // every value this node reads (each part of a split input)
    std::vector<Part> input_parts;
    for (const std::string& in : node.inputs) {
      const int p = graph_.InputNode(in) + 1;
      if (parts_of[p].empty()) {
        inputs.push_back(value_of[p]);
        const Dims& dims = plan_.values_[value_of[p]].md.dims();
        input_parts.push_back({value_of[p], dims.size() > 1 ? dims[1] : 0});
      } else {
        for (const Part& part : parts_of[p]) inputs.push_back(part.value);
        input_parts.insert(input_parts.end(), parts_of[p].begin(), parts_of[p].end());
      }
    }
    const bool split_input = inputs.size() > node.inputs.size();
    if (split_input && node.type != LayerType::kConvolution && node.type != LayerType::kPooling) {
      throw Error("internal: layer '" + node.name + "' reads a concatenation kept in parts");
    }
    // A concatenation kept in parts, or a pooling of one computed per part.
    if (kept_in_parts(i) || (split_input && node.type == LayerType::kPooling && !outputs.count(i) &&
                             !zeroed.count(i) && readers_take(i))) {
      std::vector<Part> parts = input_parts;
      if (node.type == LayerType::kPooling) {
        for (Part& part : parts) {
          Dims dims = WithBatch(graph_.shapes[i], batch_);
          dims[1] = part.channels;
          part.value = Pooling(node, part.value, dims);
          AddRefs(part.value, 1);
          for (int v : pending_release_) Release(v);
          pending_release_.clear();
        }
      }
      for (const Part& part : parts) AddRefs(part.value, uses[i + 1]);
      for (int v : inputs) Release(v);
      if (node.type == LayerType::kPooling) {
        for (const Part& part : parts) Release(part.value);  // the pin above
      }
      emit_output_parts(i, parts);
      parts_of[i + 1] = std::move(parts);
      continue;
    }

    // A ReLU/Clip/GELU (any oneDNN eltwise) that is the only reader of a convolution, inner
    // product or matrix product whose own output is not wanted runs as a post-op of it.
    dnnl::post_ops fused;
    int result_node = i;
    auto only_reader = [&](int of) {
      return needed_consumers[of].size() == 1 && !outputs.count(of) && !zeroed.count(of)
                 ? needed_consumers[of][0]
                 : -1;
    };
    // A residual Add reading a convolution (its only reader) and a value computed before, that no
    // later step reads: the convolution adds into that value's buffer (a sum post-op), and the
    // Add's own only-reader activation follows as a post-op too.
    int sum_into = -1;
    if (node.type == LayerType::kConvolution && !split_input && only_reader(i) >= 0) {
      const int a = only_reader(i);
      const LayerDef& add = graph_.nodes[a];
      if (add.type == LayerType::kAdd && add.inputs.size() == 2) {
        const int first = graph_.InputNode(add.inputs[0]);
        const int other = (first == i ? graph_.InputNode(add.inputs[1]) : first) + 1;
        const int ov = parts_of[other].empty() ? value_of[other] : -1;
        if (other != i + 1 && ov >= 0 && CanOverwrite(ov) &&
            plan_.values_[ov].md.dims() == WithBatch(graph_.shapes[i], batch_)) {
          sum_into = ov;
          fused.append_sum(1.0f);
          fused_away[a] = true;
          result_node = a;
        }
      }
    }
    if ((node.type == LayerType::kConvolution || node.type == LayerType::kInnerProduct ||
         node.type == LayerType::kMatMul) &&
        only_reader(result_node) >= 0) {
      const int c = only_reader(result_node);
      if (FusedActivation(graph_.nodes[c], fused)) {
        fused_away[c] = true;
        result_node = c;
      }
    }
    int out = split_input
                  ? SplitConvolution(node, input_parts, WithBatch(graph_.shapes[i], batch_), fused)
                  : Layer(i, inputs, fused, sum_into);
    AddRefs(out, 1);  // pinned while this node's steps are emitted
    for (int v : pending_release_) Release(v);
    pending_release_.clear();
    for (int v : inputs) Release(v);
    if (sum_into >= 0) Release(sum_into);  // the Add's read of it
    if (zeroed.count(result_node)) {
      const size_t k = std::find(zeroing_nodes.begin(), zeroing_nodes.end(), result_node) -
                       zeroing_nodes.begin();
      const int masked = Binary(dnnl::algorithm::binary_mul, out, -1, plan_.mask_memories_[k]);
      AddRefs(masked, 1);
      Release(out);
      out = masked;
    }
    value_of[result_node + 1] = out;
    emit_output(result_node, out);
    AddRefs(out, uses[result_node + 1]);
    Release(out);
  }

  // Allocate the buffers and bind every value to its memory.
  for (size_t bytes : buffer_sizes_) {
    plan_.buffers_.push_back(AllocateFloats(bytes));
    plan_.activation_bytes_ += bytes;
  }
  for (const Value& v : plan_.values_) {
    if (v.buffer < 0) {  // views of the caller's input get its address at every Run
      plan_.input_memories_.emplace_back(v.md, plan_.engine_, static_cast<void*>(nullptr));
      plan_.value_memories_.push_back(plan_.input_memories_.back());
    } else {
      plan_.value_memories_.emplace_back(v.md, plan_.engine_, plan_.buffers_[v.buffer].get());
    }
  }
  plan_.scratchpad_ =
      memory(PlainDesc({static_cast<int64_t>(scratchpad_bytes_ / 4 + 16)}), plan_.engine_);
  for (Step& step : plan_.steps_) {
    for (const auto& [arg, value] : step.value_args) step.args[arg] = plan_.value_memories_[value];
    if (step.primitive) step.args[DNNL_ARG_SCRATCHPAD] = plan_.scratchpad_;
  }
}

}  // namespace vprfilter::internal
