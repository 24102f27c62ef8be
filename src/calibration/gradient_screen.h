#pragma once

// Internal: the first-order estimate of every candidate's objective that the gradient-screened
// search ranks candidates by (method.md, "Gradient-screened search").

#include <memory>
#include <string>
#include <vector>

#include "candidate_evaluators.h"
#include "greedy_search.h"
#include "vprfilter/network/input_gradient.h"
#include "vprfilter/network/network_def.h"

namespace vprfilter::internal {

// J of one set's descriptors (rows as for TripletObjective) and dJ / d descriptors into
// `gradient` (rows x length). A distance of zero (or, for kCosine, a zero descriptor) contributes
// no gradient.
ObjectiveTerms TripletObjectiveGradient(SearchObjective kind, const float* descriptors,
                                        int64_t rows, int64_t length, float* gradient);

// With X the filter layer's output under R (channels of R zeroed) and m a per-channel mask on X,
// removing channel j sets m_j from 1 to 0, so to first order
//   J(R + {j}) ~ J(R) - dJ/dm_j = J(R) - sum over images and positions of X_j * dJ/dX_j,
// dJ/dX by one forward and one backward pass through the layers from F to E. For a token F
// (n x T x C) the positions are the tokens whose channels are filtered (all but the first
// tokens.kept_tokens).
class GradientScreen : public CandidateScreen {
 public:
  // filter_shape: F's output for one set's images (batch included); tokens: F's kept prefix
  // tokens and E's patch grid.
  GradientScreen(const NetworkDef& def, const std::string& filter_layer,
                 const std::string& extract_layer, const Shape& filter_shape,
                 SearchObjective objective, int num_threads, const TokenContext& tokens = {});

  // F's activations of the set the next estimates are for (filter_shape()).
  void StartSet(const Tensor& filter_activations);
  const Shape& filter_shape() const { return filter_shape_; }

  std::vector<double> Estimate(const std::vector<int64_t>& removed) override;

 private:
  std::string extract_layer_;
  Shape filter_shape_;
  SearchObjective objective_;
  TokenContext tokens_;
  std::unique_ptr<InputGradient> tail_;  // null when F = E
  Tensor activations_;
};

// The estimates of a sum of sets' objectives (aggregate joint): the sum of each set's, from one
// screen started on each set's activations in turn.
class SummedScreen : public CandidateScreen {
 public:
  SummedScreen(GradientScreen& screen, std::vector<const Tensor*> activations)
      : screen_(screen), activations_(std::move(activations)) {}
  std::vector<double> Estimate(const std::vector<int64_t>& removed) override;

 private:
  GradientScreen& screen_;
  std::vector<const Tensor*> activations_;
};

}  // namespace vprfilter::internal
