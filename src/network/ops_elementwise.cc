// The element-wise layers of a plan: unary functions, binary operations and sums.

#include "plan_builder.h"

namespace vprfilter::internal {

int ExecutionPlan::Builder::Eltwise(dnnl::algorithm alg, float alpha, float beta, int in) {
  const memory::desc& md = plan_.values_[in].md;
  dnnl::eltwise_forward::desc desc(dnnl::prop_kind::forward_inference, alg, md, alpha, beta);
  dnnl::eltwise_forward::primitive_desc pd(desc, Attr(), plan_.engine_);
  const int out = CanOverwrite(in) ? NewValue(md, plan_.values_[in].buffer) : NewValue(md);
  Step& step = AddStep(dnnl::eltwise_forward(pd), pd.scratchpad_desc().get_size());
  step.value_args = {{DNNL_ARG_SRC, in}, {DNNL_ARG_DST, out}};
  return out;
}

int ExecutionPlan::Builder::Binary(dnnl::algorithm alg, int a, int b_value,
                                   const memory& b_memory) {
  const memory::desc md = plan_.values_[a].md;  // a copy: Reordered() may grow values_
  int b = b_value;
  if (b >= 0) b = Reordered(b, md);
  dnnl::binary::desc desc(alg, md, b >= 0 ? plan_.values_[b].md : b_memory.get_desc(), md);
  dnnl::binary::primitive_desc pd(desc, Attr(), plan_.engine_);
  const int out = CanOverwrite(a) ? NewValue(md, plan_.values_[a].buffer) : NewValue(md);
  Step& step = AddStep(dnnl::binary(pd), pd.scratchpad_desc().get_size());
  step.value_args = {{DNNL_ARG_SRC_0, a}, {DNNL_ARG_DST, out}};
  if (b >= 0) {
    step.value_args.push_back({DNNL_ARG_SRC_1, b});
    if (b != b_value) ReleaseLater(b);
  } else {
    step.args[DNNL_ARG_SRC_1] = b_memory;
  }
  return out;
}

int ExecutionPlan::Builder::Sum(const std::vector<int>& inputs) {
  int acc = inputs[0];
  for (size_t i = 1; i < inputs.size(); ++i) {
    const int next = Binary(dnnl::algorithm::binary_add, acc, inputs[i], memory());
    if (i > 1) ReleaseLater(acc);  // intermediate sums are read once
    if (i + 1 < inputs.size()) AddRefs(next, 1);
    acc = next;
  }
  return acc;
}

}  // namespace vprfilter::internal
