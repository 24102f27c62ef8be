#include "vprfilter/calibration/filter_search.h"

#include "candidate_evaluators.h"
#include "core/omp_threads.h"
#include "greedy_search.h"
#include "vprfilter/core/error.h"

namespace vprfilter {

ScoreMode ParseScoreMode(const std::string& text) {
  if (text == "true") return ScoreMode::kTrue;
  if (text == "reference") return ScoreMode::kReference;
  throw Error("SearchOptions::score '" + text + "': expected 'true' or 'reference'");
}

const char* ScoreModeName(ScoreMode mode) {
  return mode == ScoreMode::kReference ? "reference" : "true";
}

const char* SearchStrategyName(SearchStrategy strategy) {
  switch (strategy) {
    case SearchStrategy::kSameLayer:
      return "same-layer";
    case SearchStrategy::kIncremental:
      return "incremental";
    case SearchStrategy::kTail:
      return "tail";
  }
  return "?";
}

namespace {

void ValidateLayers(const Network& network, const SearchOptions& options) {
  if (!network.HasLayer(options.filter_layer)) {
    throw Error("SearchOptions::filter_layer '" + options.filter_layer +
                "' is not in the model (run `vprfilter info` to list layers)");
  }
  if (!network.HasLayer(options.extract_layer)) {
    throw Error("SearchOptions::extract_layer '" + options.extract_layer +
                "' is not in the model (run `vprfilter info` to list layers)");
  }
  if (options.filter_layer != options.extract_layer &&
      !network.ComesBefore(options.filter_layer, options.extract_layer)) {
    throw Error("SearchOptions::extract_layer '" + options.extract_layer +
                "' comes before SearchOptions::filter_layer '" + options.filter_layer +
                "'; the filter layer must be the extraction layer or an "
                "earlier one");
  }
  if (network.OutputShape(options.filter_layer).size() < 2) {
    throw Error("SearchOptions::filter_layer '" + options.filter_layer +
                "' has no channels to remove");
  }
}

}  // namespace

struct FilterSearch::Impl {
  Network* network = nullptr;
  SearchOptions options;
  SearchStrategy strategy = SearchStrategy::kSameLayer;
  int64_t channels = 0, iterations = 0;
  std::unique_ptr<internal::StackedEvaluator> stacked;
};

FilterSearch::FilterSearch(Network& network, SearchOptions options)
    : impl_(std::make_unique<Impl>()) {
  ValidateLayers(network, options);
  impl_->network = &network;
  impl_->options = options;
  impl_->channels = network.OutputShape(options.filter_layer)[1];
  impl_->iterations = internal::GreedyIterations(impl_->channels, options);
  // The evaluators' own oneDNN primitives use the network's thread count, as its Forward does.
  const internal::ScopedOmpThreads threads(network.options().num_threads);
  if (options.candidates_per_pass < 1) {
    throw Error("SearchOptions::candidates_per_pass must be >= 1, got " +
                std::to_string(options.candidates_per_pass));
  }
  if (options.filter_layer == options.extract_layer) {
    impl_->strategy = SearchStrategy::kSameLayer;
    return;
  }
  std::string reason;
  impl_->stacked =
      internal::MakeIncrementalEvaluator(network.def(), options.filter_layer, options.extract_layer,
                                         options.candidates_per_pass, reason);
  if (impl_->stacked) {
    impl_->strategy = SearchStrategy::kIncremental;
  } else {
    impl_->strategy = SearchStrategy::kTail;
    impl_->stacked = internal::MakeTailEvaluator(
        network.def(), options.filter_layer, options.extract_layer, options.candidates_per_pass);
  }
}

FilterSearch::~FilterSearch() = default;

SearchStrategy FilterSearch::strategy() const { return impl_->strategy; }
int64_t FilterSearch::channels() const { return impl_->channels; }
int64_t FilterSearch::iterations() const { return impl_->iterations; }

SetResult FilterSearch::Run(const Tensor& images, const CalibrationSet& set,
                            const IterationCallback& progress) {
  if (images.rank() != 4 || images.dim(0) < 3) {
    throw Error("a calibration set needs a query, a reference and at least one negative image");
  }
  const internal::ScopedOmpThreads threads(impl_->network->options().num_threads);
  SetResult result;
  if (impl_->stacked) {
    impl_->stacked->StartSet(impl_->network->Forward(images, {impl_->options.filter_layer})[0]);
    result = internal::GreedySearch(*impl_->stacked, impl_->channels, impl_->options, progress);
  } else {
    internal::SetContext context{impl_->network, impl_->options.filter_layer,
                                 impl_->options.extract_layer, images};
    auto evaluator = internal::MakeSameLayerEvaluator(context);
    result = internal::GreedySearch(*evaluator, impl_->channels, impl_->options, progress);
  }
  result.set = set;
  return result;
}

SetResult NaiveFilterSearch(Network& network, const SearchOptions& options, const Tensor& images,
                            const CalibrationSet& set) {
  ValidateLayers(network, options);
  internal::SetContext context{&network, options.filter_layer, options.extract_layer, images};
  auto evaluator = internal::MakeNaiveEvaluator(context);
  SetResult result =
      internal::GreedySearch(*evaluator, network.OutputShape(options.filter_layer)[1], options, {});
  result.set = set;
  return result;
}

}  // namespace vprfilter
