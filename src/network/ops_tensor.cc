// The layers of a plan that move data: reshape (an alias), concatenation, softmax,
// transposition, constants and slices.

#include "plan_builder.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

namespace vprfilter::internal {

// A reshape is free on plain (C order) data: the new value aliases the buffer.
int ExecutionPlan::Builder::Reshaped(int in, const Dims& out_dims) {
  int src = plan_.values_[in].buffer < 0 ? -1 : Plain(in);
  if (src < 0) {  // never alias the caller's input: copy it
    src = NewValue(plan_.values_[in].md);
    AddRefs(src, 1);
    dnnl::reorder::primitive_desc pd(plan_.engine_, plan_.values_[in].md, plan_.engine_,
                                     plan_.values_[src].md, Attr());
    AddStep(dnnl::reorder(pd), 0).value_args = {{DNNL_ARG_FROM, in}, {DNNL_ARG_TO, src}};
  }
  const int out = NewValue(PlainDesc(out_dims), plan_.values_[src].buffer);
  if (src != in) ReleaseLater(src);
  return out;
}

int ExecutionPlan::Builder::Concat(const LayerDef& node, const std::vector<int>& inputs,
                                   const Dims& out_dims) {
  std::vector<memory::desc> mds;
  for (int v : inputs) mds.push_back(plan_.values_[v].md);
  int64_t axis = std::get<ConcatParams>(node.params).axis;
  if (axis < 0) axis += static_cast<int64_t>(out_dims.size());
  dnnl::concat::primitive_desc pd(static_cast<int>(axis), mds, plan_.engine_, Attr());
  const int out = NewValue(pd.dst_desc());
  Step& step = AddStep(dnnl::concat(pd), pd.scratchpad_desc().get_size());
  for (size_t i = 0; i < inputs.size(); ++i) {
    step.value_args.push_back({DNNL_ARG_MULTIPLE_SRC + static_cast<int>(i), inputs[i]});
  }
  step.value_args.push_back({DNNL_ARG_DST, out});
  return out;
}

int ExecutionPlan::Builder::Softmax(const LayerDef& node, int in, const Dims& out_dims) {
  const auto& p = std::get<SoftmaxParams>(node.params);
  int64_t axis = p.axis < 0 ? p.axis + static_cast<int64_t>(out_dims.size()) : p.axis;
  const int plain = Plain(in);
  memory::desc md = plan_.values_[plain].md;
  if (p.flatten_from_axis && axis + 1 < static_cast<int64_t>(out_dims.size())) {
    int64_t outer = 1, inner = 1;
    for (int64_t d = 0; d < static_cast<int64_t>(out_dims.size()); ++d) {
      (d < axis ? outer : inner) *= out_dims[d];
    }
    md = PlainDesc({outer, inner});
    axis = 1;
  }
  // softmax_v2 computes the log variant in one pass (shifted by the maximum, as ONNX's reference).
  const dnnl::algorithm alg =
      p.log ? dnnl::algorithm::softmax_log : dnnl::algorithm::softmax_accurate;
  dnnl::softmax_v2_forward::desc desc(dnnl::prop_kind::forward_inference, alg, md, md,
                                      static_cast<int>(axis));
  dnnl::softmax_v2_forward::primitive_desc pd(desc, Attr(), plan_.engine_);
  const int out = NewValue(PlainDesc(out_dims));
  // The view `md` and the value's layout describe the same bytes.
  const int src_view = NewValue(md, plan_.values_[plain].buffer);
  const int dst_view = NewValue(md, plan_.values_[out].buffer);
  Step& step = AddStep(dnnl::softmax_v2_forward(pd), pd.scratchpad_desc().get_size());
  step.value_args = {{DNNL_ARG_SRC, src_view}, {DNNL_ARG_DST, dst_view}};
  if (plain != in) ReleaseLater(plain);
  return out;
}

int ExecutionPlan::Builder::Transpose(const LayerDef& node, int in, const Dims& out_dims) {
  const auto& perm = std::get<TransposeParams>(node.params).perm;
  // Input axis perm[d] becomes output axis d: a reorder from the permuted view does the copy.
  std::vector<int> to_output(perm.size());
  for (size_t d = 0; d < perm.size(); ++d) to_output[perm[d]] = static_cast<int>(d);
  const int src = Plain(in);
  const memory::desc permuted = plan_.values_[src].md.permute_axes(to_output);
  const int view = View(src, permuted);
  const int out = NewValue(PlainDesc(out_dims));
  dnnl::reorder::primitive_desc pd(plan_.engine_, permuted, plan_.engine_, plan_.values_[out].md,
                                   Attr());
  AddStep(dnnl::reorder(pd), pd.scratchpad_desc().get_size()).value_args = {{DNNL_ARG_FROM, view},
                                                                            {DNNL_ARG_TO, out}};
  if (src != in) ReleaseLater(src);
  return out;
}

// Written at every run (a class token is a few hundred floats): one copy per batch item.
int ExecutionPlan::Builder::Constant(const LayerDef& node, const Dims& out_dims) {
  const int out = NewValue(PlainDesc(out_dims));
  Step& step =
      AddCustomStep([values = node.blobs.at(0).values()](std::unordered_map<int, memory>& args) {
        const memory& dst = args.at(DNNL_ARG_DST);
        float* to = static_cast<float*>(dst.get_data_handle());
        const size_t count = dst.get_desc().get_size() / sizeof(float) / values.size();
        for (size_t i = 0; i < count; ++i) {
          std::copy(values.begin(), values.end(), to + i * values.size());
        }
      });
  step.value_args = {{DNNL_ARG_DST, out}};
  return out;
}

// Unit steps: a reorder from oneDNN's sub-memory view. Other steps: a loop copying the runs
// that stay contiguous (the dims after the last sliced one, and that one too when its step is 1).
int ExecutionPlan::Builder::Slice(const LayerDef& node, int in, const Dims& out_dims) {
  const auto& p = std::get<SliceParams>(node.params);
  const int src = Plain(in);
  const Dims in_dims = plan_.values_[src].md.dims();
  Dims window = in_dims, offsets(in_dims.size(), 0);
  bool unit_steps = true;
  for (size_t i = 0; i < p.axes.size(); ++i) {
    window[p.axes[i]] = p.counts[i];
    offsets[p.axes[i]] = p.starts[i];
    unit_steps = unit_steps && p.steps[i] == 1;
  }
  const int out = NewValue(PlainDesc(out_dims));
  const int dst = View(out, PlainDesc(window));
  if (unit_steps) {
    const memory::desc part = plan_.values_[src].md.submemory_desc(window, offsets);
    const int view = View(src, part);
    dnnl::reorder::primitive_desc pd(plan_.engine_, part, plan_.engine_, plan_.values_[dst].md,
                                     Attr());
    AddStep(dnnl::reorder(pd), pd.scratchpad_desc().get_size()).value_args = {{DNNL_ARG_FROM, view},
                                                                              {DNNL_ARG_TO, dst}};
  } else {
    Dims step(in_dims.size(), 1);
    for (size_t i = 0; i < p.axes.size(); ++i) step[p.axes[i]] = p.steps[i];
    const size_t last = static_cast<size_t>(p.axes.back());
    int64_t run = 1;
    for (size_t d = last + 1; d < in_dims.size(); ++d) run *= in_dims[d];
    const size_t outer_rank = step[last] == 1 ? last : last + 1;
    if (step[last] == 1) run *= window[last];
    Step& s = AddCustomStep(
        [in_dims, window, offsets, step, run, outer_rank](std::unordered_map<int, memory>& args) {
          const float* x = static_cast<const float*>(args.at(DNNL_ARG_SRC).get_data_handle());
          float* y = static_cast<float*>(args.at(DNNL_ARG_DST).get_data_handle());
          const Dims in_strides = PlainStrides(in_dims);
          int64_t runs = 1;
          for (size_t d = 0; d < outer_rank; ++d) runs *= window[d];
#pragma omp parallel for
          for (int64_t r = 0; r < runs; ++r) {
            int64_t rest = r, at = 0;
            for (size_t d = outer_rank; d-- > 0;) {
              at += (offsets[d] + (rest % window[d]) * step[d]) * in_strides[d];
              rest /= window[d];
            }
            if (outer_rank < window.size()) at += offsets[outer_rank] * in_strides[outer_rank];
            std::copy_n(x + at, run, y + r * run);
          }
        });
    s.value_args = {{DNNL_ARG_SRC, src}, {DNNL_ARG_DST, dst}};
  }
  if (src != in) ReleaseLater(src);
  return out;
}

}  // namespace vprfilter::internal
