#include "execution_plan.h"

#include <cstring>

#include "plan_builder.h"

namespace vprfilter::internal {

ExecutionPlan::ExecutionPlan(const ExecGraph& graph, int64_t batch,
                             const std::vector<int>& output_nodes,
                             const std::vector<int>& zeroing_nodes, const dnnl::engine& engine,
                             ComputePrecision precision)
    : engine_(engine) {
  Builder(*this, graph, batch, precision).Build(output_nodes, zeroing_nodes);
}

void ExecutionPlan::Run(dnnl::stream& stream, const float* input,
                        const std::vector<float*>& outputs,
                        const std::vector<std::vector<float>>& masks) {
  for (memory& m : input_memories_) m.set_data_handle(const_cast<float*>(input));
  for (size_t k = 0; k < outputs.size(); ++k) output_memories_[k].set_data_handle(outputs[k]);
  for (auto& [view, k] : output_views_) view.set_data_handle(outputs[k]);
  for (size_t k = 0; k < masks.size(); ++k) {
    std::memcpy(mask_memories_[k].get_data_handle(), masks[k].data(),
                masks[k].size() * sizeof(float));
  }
  for (Step& step : steps_) {
    if (step.custom) {
      stream.wait();
      step.custom(step.args);
    } else {
      step.primitive.execute(stream, step.args);
    }
  }
  stream.wait();
}

}  // namespace vprfilter::internal
