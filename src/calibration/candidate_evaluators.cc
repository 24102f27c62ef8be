#include "candidate_evaluators.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "subnetwork.h"
#include "vprfilter/core/error.h"
#include "vprfilter/descriptors/descriptor.h"

namespace vprfilter::internal {

void CopyWithZeroedChannels(const Tensor& activations, const std::vector<int64_t>& removed,
                            int64_t extra, float* out, int64_t kept_tokens) {
  if (activations.rank() == 3) {  // tokens n x T x C: the channels are the last axis
    const int64_t n = activations.dim(0), t = activations.dim(1), c = activations.dim(2);
    std::memcpy(out, activations.data(), activations.size() * sizeof(float));
    for (int64_t i = 0; i < n; ++i) {
      for (int64_t k = kept_tokens; k < t; ++k) {
        float* token = out + (i * t + k) * c;
        for (int64_t ch : removed) token[ch] = 0.0f;
        if (extra >= 0) token[extra] = 0.0f;
      }
    }
    return;
  }
  const int64_t n = activations.dim(0), c = activations.dim(1);
  const int64_t plane = activations.size() / (n * c);
  std::memcpy(out, activations.data(), activations.size() * sizeof(float));
  for (int64_t i = 0; i < n; ++i) {
    for (int64_t ch : removed) std::fill_n(out + (i * c + ch) * plane, plane, 0.0f);
    if (extra >= 0) std::fill_n(out + (i * c + extra) * plane, plane, 0.0f);
  }
}

std::vector<std::vector<int64_t>> CandidatePasses(const std::vector<int64_t>& candidates,
                                                  int64_t max_pass) {
  std::vector<std::vector<int64_t>> passes;
  for (size_t start = 0; start < candidates.size(); start += max_pass) {
    const size_t end = std::min(candidates.size(), start + static_cast<size_t>(max_pass));
    std::vector<int64_t> pass(candidates.begin() + start, candidates.begin() + end);
    size_t rounded = 1;
    while (rounded < pass.size()) rounded *= 2;
    pass.resize(std::min<size_t>(rounded, max_pass), pass.back());
    passes.push_back(std::move(pass));
  }
  return passes;
}

void StackedObjectives(SearchObjective objective, const Tensor& extract_output, int64_t images,
                       int64_t count, std::vector<double>& scores, const TokenGrid& grid) {
  const Tensor descriptors = ComputeDescriptors(extract_output, grid);
  const int64_t length = descriptors.dim(1);
  for (int64_t g = 0; g < count; ++g) {
    scores.push_back(
        TripletObjective(objective, descriptors.data() + g * images * length, images, length)
            .objective);
  }
}

namespace {

// --- naive -------------------------------------------------------------------------------------

class NaiveEvaluator : public CandidateEvaluator {
 public:
  explicit NaiveEvaluator(const SetContext& context) : context_(context) {}
  void SetBase(const std::vector<int64_t>& removed) override { base_ = removed; }
  void Evaluate(const std::vector<int64_t>& candidates, std::vector<double>& scores) override {
    scores.clear();
    for (int64_t j : candidates) {
      std::vector<int64_t> removed = base_;
      removed.push_back(j);
      scores.push_back(EvaluateSelection(removed).objective);
    }
  }
  ObjectiveTerms EvaluateSelection(const std::vector<int64_t>& removed) override {
    const Tensor out = context_.network->Forward(
        context_.images, {context_.extract_layer},
        {{context_.filter_layer, removed, context_.tokens.kept_tokens}})[0];
    const Tensor d = ComputeDescriptors(out, context_.tokens.grid);
    return TripletObjective(context_.objective, d.data(), d.dim(0), d.dim(1));
  }

 private:
  SetContext context_;
  std::vector<int64_t> base_;
};

// --- same layer --------------------------------------------------------------------------------

// With F = E a removed channel contributes zeros to every descriptor, so each squared distance
// (kEuclidean), squared norm and dot product (kCosine) is a sum of per-channel terms, and
// J(R + {j}) follows from the unfiltered descriptors.
class SameLayerEvaluator : public CandidateEvaluator {
 public:
  explicit SameLayerEvaluator(const SetContext& context) : objective_(context.objective) {
    const Tensor out = context.network->Forward(context.images, {context.extract_layer})[0];
    const Tensor d = ComputeDescriptors(out, context.tokens.grid);
    rows_ = d.dim(0);
    // F = E: a token tensor's descriptor is of its patch tokens only, so kept prefix tokens
    // change nothing and the per-channel sums hold either way.
    channels_ = ZeroableChannels(out.shape(), context.extract_layer);
    const int64_t per_channel = d.dim(1) / channels_;
    // Pair p: 0 = q-r, p >= 1 = r-n_p.
    auto row = [&](int64_t p, bool first) {
      return d.data() + (first ? (p == 0 ? 0 : 1) : (p == 0 ? 1 : p + 1)) * d.dim(1);
    };
    // Channel c's part of sum_e f(a_e, b_e).
    auto channel_sums = [&](const float* a, const float* b, bool squared_difference) {
      std::vector<double> sums(channels_, 0.0);
      for (int64_t c = 0; c < channels_; ++c) {
        for (int64_t e = c * per_channel; e < (c + 1) * per_channel; ++e) {
          const double diff = static_cast<double>(a[e]) - b[e];
          sums[c] += squared_difference ? diff * diff : static_cast<double>(a[e]) * b[e];
        }
      }
      return sums;
    };
    // terms_[t][c]: kEuclidean: t = pair p, the squared distance; kCosine: t < rows the squared
    // norm of row t, then t = rows + p the dot product of pair p.
    if (objective_ == SearchObjective::kEuclidean) {
      for (int64_t p = 0; p < rows_ - 1; ++p) {
        terms_.push_back(channel_sums(row(p, true), row(p, false), true));
      }
    } else {
      for (int64_t r = 0; r < rows_; ++r) {
        const float* x = d.data() + r * d.dim(1);
        terms_.push_back(channel_sums(x, x, false));
      }
      for (int64_t p = 0; p < rows_ - 1; ++p) {
        terms_.push_back(channel_sums(row(p, true), row(p, false), false));
      }
    }
  }
  void SetBase(const std::vector<int64_t>& removed) override { base_ = Sums(removed); }
  void Evaluate(const std::vector<int64_t>& candidates, std::vector<double>& scores) override {
    scores.clear();
    for (int64_t j : candidates) {
      std::vector<double> sums = base_;
      for (size_t t = 0; t < sums.size(); ++t) sums[t] -= terms_[t][j];
      scores.push_back(FromSums(sums).objective);
    }
  }
  ObjectiveTerms EvaluateSelection(const std::vector<int64_t>& removed) override {
    return FromSums(Sums(removed));
  }

 private:
  std::vector<double> Sums(const std::vector<int64_t>& removed) const {
    std::vector<bool> gone(channels_, false);
    for (int64_t c : removed) gone[c] = true;
    std::vector<double> sums(terms_.size(), 0.0);
    for (size_t t = 0; t < terms_.size(); ++t) {
      for (int64_t c = 0; c < channels_; ++c) {
        if (!gone[c]) sums[t] += terms_[t][c];
      }
    }
    return sums;
  }
  ObjectiveTerms FromSums(const std::vector<double>& sums) const {
    const int64_t pairs = rows_ - 1;
    auto distance = [&](int64_t p) {
      if (objective_ == SearchObjective::kEuclidean) return std::sqrt(std::max(0.0, sums[p]));
      const int64_t a = p == 0 ? 0 : 1, b = p == 0 ? 1 : p + 1;
      // A candidate's subtraction can leave a tiny negative norm where the true one is 0.
      return CosineTripletDistance(std::max(0.0, sums[a]), std::max(0.0, sums[b]), sums[rows_ + p]);
    };
    ObjectiveTerms t;
    t.positive = distance(0);
    for (int64_t p = 1; p < pairs; ++p) t.negative += distance(p);
    t.negative /= static_cast<double>(pairs - 1);
    t.objective = t.negative - t.positive;
    return t;
  }

  SearchObjective objective_;
  int64_t rows_ = 0, channels_ = 0;
  std::vector<std::vector<double>> terms_;
  std::vector<double> base_;
};

// --- tail ----------------------------------------------------------------------------------------

class TailEvaluator : public StackedEvaluator {
 public:
  TailEvaluator(const NetworkDef& def, const std::string& filter_layer,
                const std::string& extract_layer, int64_t candidates_per_pass,
                SearchObjective objective, const TokenContext& tokens)
      : extract_layer_(extract_layer),
        per_pass_(candidates_per_pass),
        objective_(objective),
        tokens_(tokens) {
    Shape single = def.input_shape;
    single[0] = 1;
    const std::vector<Shape> shapes = InferShapes(def, single);
    tail_ = std::make_unique<Network>(
        Subnetwork(def, filter_layer, shapes.at(def.FindLayer(filter_layer) + 1), extract_layer));
  }
  void StartSet(const Tensor& activations) override { activations_ = activations; }
  Network& Tail() override { return *tail_; }
  void SetBase(const std::vector<int64_t>& removed) override { base_ = removed; }
  void Evaluate(const std::vector<int64_t>& candidates, std::vector<double>& scores) override {
    scores.clear();
    const int64_t n = activations_.dim(0);
    for (const auto& pass : CandidatePasses(candidates, per_pass_)) {
      Shape shape = activations_.shape();
      shape[0] = n * static_cast<int64_t>(pass.size());
      Tensor batch(shape);
      for (size_t g = 0; g < pass.size(); ++g) {
        CopyWithZeroedChannels(activations_, base_, pass[g], batch.data() + g * activations_.size(),
                               tokens_.kept_tokens);
      }
      const Tensor out = tail_->Forward(batch, {extract_layer_})[0];
      std::vector<double> pass_scores;
      StackedObjectives(objective_, out, n, static_cast<int64_t>(pass.size()), pass_scores,
                        tokens_.grid);
      scores.insert(scores.end(), pass_scores.begin(), pass_scores.end());
    }
    scores.resize(candidates.size());  // drop the padding of the last pass
  }
  ObjectiveTerms EvaluateSelection(const std::vector<int64_t>& removed) override {
    Tensor batch(activations_.shape());
    CopyWithZeroedChannels(activations_, removed, -1, batch.data(), tokens_.kept_tokens);
    const Tensor d = ComputeDescriptors(tail_->Forward(batch, {extract_layer_})[0], tokens_.grid);
    return TripletObjective(objective_, d.data(), d.dim(0), d.dim(1));
  }

 private:
  std::string extract_layer_;
  int64_t per_pass_;
  SearchObjective objective_;
  TokenContext tokens_;
  std::unique_ptr<Network> tail_;
  Tensor activations_;
  std::vector<int64_t> base_;
};

}  // namespace

std::unique_ptr<CandidateEvaluator> MakeNaiveEvaluator(const SetContext& context) {
  return std::make_unique<NaiveEvaluator>(context);
}

std::unique_ptr<CandidateEvaluator> MakeSameLayerEvaluator(const SetContext& context) {
  return std::make_unique<SameLayerEvaluator>(context);
}

std::unique_ptr<StackedEvaluator> MakeTailEvaluator(
    const NetworkDef& def, const std::string& filter_layer, const std::string& extract_layer,
    int64_t candidates_per_pass, SearchObjective objective, const TokenContext& tokens) {
  return std::make_unique<TailEvaluator>(def, filter_layer, extract_layer, candidates_per_pass,
                                         objective, tokens);
}

}  // namespace vprfilter::internal
