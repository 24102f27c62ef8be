#pragma once

// Internal: the pattern fusions of BuildExecGraph's folding pass (exec_graph.cc) that rewrite
// several exported ops into one engine layer: the decomposed LayerNorm and the tanh GELU
// (exec_graph_fusions.cc).

#include <functional>
#include <map>
#include <string>
#include <vector>

#include "vprfilter/network/network_def.h"

namespace vprfilter::internal {

// The folding pass's state: the layers kept so far (a removed one has type kIdentity), where
// each name is kept, how many layers read each name, the definition's shapes (batch 1; the
// input's too) and the renaming of a folded-away name to the layer now computing it.
struct FoldState {
  std::vector<LayerDef>& kept;
  std::map<std::string, size_t>& position;
  std::map<std::string, int>& consumer_count;
  const std::map<std::string, Shape>& shape_of;
  std::function<void(const std::string& from, const std::string& to)> rename_folded;

  // The kept layer computing `name`, with `inputs` inputs, when `name` has that layer as its
  // only reader's source (one consumer); nullptr otherwise.
  LayerDef* SoleProducer(const std::string& name, int inputs);
  // `gone` is removed; its name now refers to `into`.
  void Remove(LayerDef& gone, const std::string& into);
};

// y = scale * x + shift with one scale and one shift for every element: a one-input kBinary
// with a single constant, or a kChannelAffine whose channels are all alike (the importer makes
// scalar Mul / Add / Div one of those). False for anything else.
bool UniformAffine(const LayerDef& layer, float& scale, float& shift);
// UniformAffine with this scale and shift (relative 1e-6 on the scale, absolute on the shift).
bool IsUniformAffine(const LayerDef& layer, float scale, float shift);

// At a kBinary Div: (x - mean(x)) / sqrt(mean((x - mean(x))^2) + eps), the means a ReduceMean
// over the last dims kept, the square a Pow by 2 or a product with itself, becomes `node` as a
// kLayerNorm (scale 1, shift 0) of x. True when fused.
bool FuseLayerNorm(FoldState& state, LayerDef& node);
// At a Mul or Add by a constant (kBinary with one input, or kChannelAffine) whose producer is a
// kLayerNorm read only by it: folded into the normalisation's scale and shift, the normalisation
// taking `node`'s name. True when folded (`node` is then dropped).
bool FoldAffineIntoLayerNorm(FoldState& state, const LayerDef& node);
// At the last product of 0.5 * x * (1 + tanh(sqrt(2 / pi) * (x + 0.044715 * x^3))) (either
// association of the 0.5, the cube a Pow by 3 or two products): `node` becomes kUnary kGeluTanh
// of x. True when fused.
bool FuseGeluTanh(FoldState& state, LayerDef& node);

}  // namespace vprfilter::internal
