#pragma once

// Internal: the network after load-time simplification, as the execution plans see it.

#include <map>
#include <string>
#include <vector>

#include "vprfilter/network/network_def.h"

namespace vprfilter::internal {

// What a name of the original NetworkDef refers to after simplification.
struct NameBinding {
  int node = -1;            // index into ExecGraph::nodes; -1 = the network input
  std::string folded_into;  // non-empty: the tensor no longer exists; ask for this one instead
};

struct ExecGraph {
  std::string input_name;
  Shape input_shape;            // as declared by the model, batch 1
  std::vector<LayerDef> nodes;  // computing layers only; inputs name other nodes or the input
  std::vector<Shape> shapes;    // output shape of each node for batch 1
  std::vector<std::vector<int>> consumers;   // per node: nodes reading it
  std::map<std::string, NameBinding> names;  // every name of the original definition

  // The node computing `name` (-1 = input). Throws Error for unknown or folded-away names.
  int Resolve(const std::string& name) const;
  // Node index of an input name of a node (-1 = the network input).
  int InputNode(const std::string& name) const { return names.at(name).node; }
};

// Folds batch norm / scale (kChannelAffine) into the preceding convolution or inner product,
// merges consecutive affines, folds zero Pad into the following convolution, a layer scale
// (multiplication by a last-dim vector) into the preceding matrix product's weights, fuses the
// exported exact GELU (Div, Erf, Add, Mul, Mul) and tanh GELU into one kUnary, the decomposed
// LayerNorm (ReduceMean, Sub, Pow, ReduceMean, Add, Sqrt, Div, then Mul and Add by constants)
// into one kLayerNorm, and turns Dropout/Identity into aliases.
ExecGraph BuildExecGraph(const NetworkDef& def);

}  // namespace vprfilter::internal
