#include "vprfilter/calibration/filter_search.h"

#include <algorithm>

#include "candidate_evaluators.h"
#include "core/omp_threads.h"
#include "gradient_screen.h"
#include "greedy_search.h"
#include "joint_search.h"
#include "search_setup.h"
#include "vprfilter/core/error.h"
#include "vprfilter/descriptors/descriptor.h"
#include "vprfilter/network/non_finite_weights.h"

namespace vprfilter {

ScoreMode ParseScoreMode(const std::string& text) {
  if (text == "true") return ScoreMode::kTrue;
  if (text == "reference") return ScoreMode::kReference;
  throw Error("FilterSearchOptions::score '" + text + "': expected 'true' or 'reference'");
}

const char* ScoreModeName(ScoreMode mode) {
  return mode == ScoreMode::kReference ? "reference" : "true";
}

const char* ToString(SearchObjective objective) {
  return objective == SearchObjective::kCosine ? "cosine" : "euclidean";
}

SearchObjective SearchObjectiveFromString(const std::string& text) {
  if (text == "euclidean") return SearchObjective::kEuclidean;
  if (text == "cosine") return SearchObjective::kCosine;
  throw Error("FilterSearchOptions::objective '" + text + "': expected 'euclidean' or 'cosine'");
}

const char* ToString(SearchMode mode) {
  return mode == SearchMode::kScreened ? "screened" : "exact";
}

SearchMode SearchModeFromString(const std::string& text) {
  if (text == "exact") return SearchMode::kExact;
  if (text == "screened") return SearchMode::kScreened;
  throw Error("FilterSearchOptions::search '" + text + "': expected 'exact' or 'screened'");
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

internal::GreedyHooks ProgressAndScreen(const IterationCallback& progress,
                                        internal::CandidateScreen* screen) {
  internal::GreedyHooks hooks;
  hooks.progress = progress;
  hooks.screen = screen;
  return hooks;
}

}  // namespace

namespace internal {

void CheckSetImages(const Tensor& images) {
  if (images.rank() != 4 || images.dim(0) < 3) {
    throw Error("a calibration set needs a query, a reference and at least one negative image");
  }
}

void ValidateLayers(const Network& network, const FilterSearchOptions& options) {
  if (!network.HasLayer(options.filter_layer)) {
    throw Error("FilterSearchOptions::filter_layer '" + options.filter_layer +
                "' is not in the model (run `vprfilter info` to list layers)");
  }
  if (!network.HasLayer(options.extract_layer)) {
    throw Error("FilterSearchOptions::extract_layer '" + options.extract_layer +
                "' is not in the model (run `vprfilter info` to list layers)");
  }
  if (options.filter_layer != options.extract_layer &&
      !network.ComesBefore(options.filter_layer, options.extract_layer)) {
    throw Error("FilterSearchOptions::extract_layer '" + options.extract_layer +
                "' comes before FilterSearchOptions::filter_layer '" + options.filter_layer +
                "'; the filter layer must be the extraction layer or an "
                "earlier one");
  }
  if (network.OutputShape(options.filter_layer).size() < 2) {
    throw Error("FilterSearchOptions::filter_layer '" + options.filter_layer +
                "' has no channels to remove");
  }
  ZeroableChannels(network.OutputShape(options.filter_layer), options.filter_layer);
  // One NaN or Inf weight up to the extraction layer makes every objective NaN, and the search
  // would then pick channels arbitrarily: refused, naming where (layers after it never run).
  const NetworkDef& def = network.def();
  const int extract = def.FindLayer(options.extract_layer);
  const auto non_finite = FindNonFiniteWeights(def, extract + 1);
  if (!non_finite.empty()) {
    std::string more;
    if (non_finite.size() > 1) {
      more = " (and " + std::to_string(non_finite.size() - 1) + " more blob" +
             (non_finite.size() > 2 ? "s" : "") + ")";
    }
    throw Error(std::string("cannot calibrate: ") + ModelFormatName(def.source_format) +
                " model '" + def.name + "' " + DescribeNonFiniteBlob(non_finite[0]) + more +
                "; non-finite weights up to FilterSearchOptions::extract_layer '" +
                options.extract_layer + "' would make every objective NaN");
  }
}

// Token tensors: F's kept prefix tokens and E's patch grid (Errors name E and the layout).
TokenContext TokensOf(const Network& network, const FilterSearchOptions& options) {
  TokenContext tokens;
  try {
    options.token_layout.Check();
    tokens.grid = DescriptorTokenGrid(network, options.extract_layer, options.token_layout);
  } catch (const Error& e) {
    throw Error(std::string("FilterSearchOptions::token_layout: ") + e.what());
  }
  if (!options.filter_prefix_tokens) {
    tokens.kept_tokens = PrefixTokensOf(network.OutputShape(options.filter_layer),
                                        network.def().input_shape, options.token_layout);
  }
  return tokens;
}

int64_t FilterChannels(const Network& network, const FilterSearchOptions& options) {
  return ZeroableChannels(network.OutputShape(options.filter_layer), options.filter_layer);
}

}  // namespace internal

using internal::CheckSetImages;
using internal::FilterChannels;
using internal::TokensOf;
using internal::ValidateLayers;

void ApplyValidatedCut(SetResult& result, const std::vector<double>& validation) {
  if (validation.size() != result.curve.size()) {
    throw Error("the validated cut needs one value per greedy iteration: " +
                std::to_string(validation.size()) + " for " + std::to_string(result.curve.size()));
  }
  result.validation = validation;
  result.own_best_iteration = result.best_iteration;
  result.best_iteration = internal::BestIteration(validation);
  const int64_t length = result.curve[result.best_iteration].num_removed;
  if (static_cast<int64_t>(result.removal_order.size()) < length) {
    throw Error("the validated cut needs the whole removal order of the set's search");
  }
  result.selected_channels.assign(result.removal_order.begin(),
                                  result.removal_order.begin() + length);
}

struct FilterSearch::Impl {
  Network* network = nullptr;
  FilterSearchOptions options;
  SearchStrategy strategy = SearchStrategy::kSameLayer;
  int64_t channels = 0, iterations = 0;
  internal::TokenContext tokens;
  std::unique_ptr<internal::StackedEvaluator> stacked;
  std::unique_ptr<internal::GradientScreen> screen;  // SearchMode::kScreened, per set size

  // The screen for a set whose F activations are `activations`; null for the exact search.
  internal::CandidateScreen* ScreenFor(const Tensor& activations) {
    if (options.search != SearchMode::kScreened) return nullptr;
    if (!screen || screen->filter_shape() != activations.shape()) {
      screen = std::make_unique<internal::GradientScreen>(
          network->def(), options.filter_layer, options.extract_layer, activations.shape(),
          options.objective, network->options().num_threads, tokens);
    }
    screen->StartSet(activations);
    return screen.get();
  }
};

FilterSearch::FilterSearch(Network& network, FilterSearchOptions options)
    : impl_(std::make_unique<Impl>()) {
  ValidateLayers(network, options);
  impl_->network = &network;
  impl_->options = options;
  impl_->channels = FilterChannels(network, options);
  impl_->tokens = TokensOf(network, options);
  impl_->iterations = internal::GreedyIterations(impl_->channels, options);
  // The evaluators' own oneDNN primitives use the network's thread count, as its Forward does.
  const internal::ScopedOmpThreads threads(network.options().num_threads);
  if (options.candidates_per_pass < 1) {
    throw Error("FilterSearchOptions::candidates_per_pass must be >= 1, got " +
                std::to_string(options.candidates_per_pass));
  }
  if (options.filter_layer == options.extract_layer) {
    impl_->strategy = SearchStrategy::kSameLayer;
    return;
  }
  std::string reason;
  impl_->stacked = internal::MakeIncrementalEvaluator(
      network.def(), options.filter_layer, options.extract_layer, options.candidates_per_pass,
      options.objective, impl_->tokens, reason);
  if (impl_->stacked) {
    impl_->strategy = SearchStrategy::kIncremental;
  } else {
    // Still exact, only slower: every candidate runs the whole F -> E tail.
    Warn(options.warning,
         "calibration: the exact search cannot update the first layer after filter layer '" +
             options.filter_layer + "' linearly (" + reason +
             "), so it recomputes every layer from it to '" + options.extract_layer +
             "' for each candidate (strategy tail)");
    impl_->strategy = SearchStrategy::kTail;
    impl_->stacked =
        internal::MakeTailEvaluator(network.def(), options.filter_layer, options.extract_layer,
                                    options.candidates_per_pass, options.objective, impl_->tokens);
  }
}

FilterSearch::~FilterSearch() = default;

SearchStrategy FilterSearch::strategy() const { return impl_->strategy; }
int64_t FilterSearch::channels() const { return impl_->channels; }
int64_t FilterSearch::iterations() const { return impl_->iterations; }

SetResult FilterSearch::Run(const Tensor& images, const CalibrationSet& set,
                            const IterationCallback& progress) {
  CheckSetImages(images);
  const internal::ScopedOmpThreads threads(impl_->network->options().num_threads);
  SetResult result;
  const bool screened = impl_->options.search == SearchMode::kScreened;
  Tensor activations;
  if (impl_->stacked || screened) {
    activations = impl_->network->Forward(images, {impl_->options.filter_layer})[0];
  }
  const internal::GreedyHooks hooks = ProgressAndScreen(progress, impl_->ScreenFor(activations));
  if (impl_->stacked) {
    impl_->stacked->StartSet(activations);
    result = internal::GreedySearch(*impl_->stacked, impl_->channels, impl_->options, hooks);
  } else {
    internal::SetContext context{
        impl_->network, impl_->options.filter_layer, impl_->options.extract_layer,
        images,         impl_->options.objective,    impl_->tokens};
    auto evaluator = internal::MakeSameLayerEvaluator(context);
    result = internal::GreedySearch(*evaluator, impl_->channels, impl_->options, hooks);
  }
  result.set = set;
  return result;
}

JointSearchResult FilterSearch::RunJoint(const std::vector<Tensor>& images,
                                         const std::vector<CalibrationSet>& sets,
                                         const JointSearchHooks& hooks) {
  if (images.size() != sets.size()) {
    throw Error("the joint search needs the images of every set: " + std::to_string(images.size()) +
                " image batches for " + std::to_string(sets.size()) + " sets");
  }
  const internal::ScopedOmpThreads threads(impl_->network->options().num_threads);
  const bool screened = impl_->options.search == SearchMode::kScreened;
  std::vector<Tensor> activations;
  if (impl_->stacked || screened) {
    for (const Tensor& batch : images) activations.push_back(FilterActivations(batch));
  }
  // Screened: the estimates of the summed objective are the sums of the sets' estimates.
  std::unique_ptr<internal::SummedScreen> screen;
  if (screened && !activations.empty()) {
    std::vector<const Tensor*> sets_activations;
    for (const Tensor& a : activations) sets_activations.push_back(&a);
    impl_->ScreenFor(activations.front());
    screen = std::make_unique<internal::SummedScreen>(*impl_->screen, sets_activations);
  }
  if (impl_->stacked) {
    // One evaluator (and its plans) for all sets: switched to set i when another used it last.
    size_t current = sets.size();
    auto select = [&](size_t i) -> internal::CandidateEvaluator& {
      if (current != i) impl_->stacked->StartSet(activations[i]);
      current = i;
      return *impl_->stacked;
    };
    return internal::JointGreedySearch(select, impl_->channels, impl_->options, sets, hooks,
                                       screen.get());
  }
  std::vector<std::unique_ptr<internal::CandidateEvaluator>> evaluators;
  for (const Tensor& batch : images) {
    CheckSetImages(batch);
    evaluators.push_back(internal::MakeSameLayerEvaluator(
        {impl_->network, impl_->options.filter_layer, impl_->options.extract_layer, batch,
         impl_->options.objective, impl_->tokens}));
  }
  return internal::JointGreedySearch(
      [&](size_t i) -> internal::CandidateEvaluator& { return *evaluators[i]; }, impl_->channels,
      impl_->options, sets, hooks, screen.get());
}

Tensor FilterSearch::FilterActivations(const Tensor& images) {
  CheckSetImages(images);
  const internal::ScopedOmpThreads threads(impl_->network->options().num_threads);
  return impl_->network->Forward(images, {impl_->options.filter_layer})[0];
}

std::vector<double> FilterSearch::SetObjectives(const std::vector<int64_t>& removed,
                                                const std::vector<const Tensor*>& activations) {
  const internal::ScopedOmpThreads threads(impl_->network->options().num_threads);
  const SearchObjective objective = impl_->options.objective;
  std::vector<double> objectives;
  const size_t per_pass = static_cast<size_t>(impl_->options.candidates_per_pass);
  for (size_t start = 0; start < activations.size(); start += per_pass) {
    const size_t end = std::min(activations.size(), start + per_pass);
    // The sets' F activations with `removed` zeroed, stacked along the batch.
    Shape shape = activations[start]->shape();
    std::vector<int64_t> rows;
    shape[0] = 0;
    for (size_t i = start; i < end; ++i) {
      rows.push_back(activations[i]->dim(0));
      shape[0] += rows.back();
    }
    Tensor batch(shape);
    float* out = batch.data();
    for (size_t i = start; i < end; ++i) {
      if (activations[i]->size() / activations[i]->dim(0) != batch.size() / shape[0]) {
        throw Error("the sets' activations of '" + impl_->options.filter_layer +
                    "' differ in shape");
      }
      internal::CopyWithZeroedChannels(*activations[i], removed, -1, out,
                                       impl_->tokens.kept_tokens);
      out += activations[i]->size();
    }
    // With F = E the masked activations are E's output.
    const Tensor descriptors = ComputeDescriptors(
        impl_->stacked ? impl_->stacked->Tail().Forward(batch, {impl_->options.extract_layer})[0]
                       : batch,
        impl_->tokens.grid);
    const int64_t length = descriptors.dim(1);
    int64_t row = 0;
    for (int64_t n : rows) {
      objectives.push_back(
          internal::TripletObjective(objective, descriptors.data() + row * length, n, length)
              .objective);
      row += n;
    }
  }
  return objectives;
}

std::vector<double> FilterSearch::ValidationCurve(const SetResult& result,
                                                  const std::vector<const Tensor*>& other_sets) {
  if (other_sets.empty()) throw Error("the validated cut needs at least one other set");
  std::vector<double> validation;
  for (const IterationRecord& record : result.curve) {
    const std::vector<int64_t> prefix(result.removal_order.begin(),
                                      result.removal_order.begin() + record.num_removed);
    double sum = 0;
    for (double j : SetObjectives(prefix, other_sets)) sum += j;
    validation.push_back(sum / static_cast<double>(other_sets.size()));
  }
  return validation;
}

SetResult NaiveFilterSearch(Network& network, const FilterSearchOptions& options,
                            const Tensor& images, const CalibrationSet& set) {
  ValidateLayers(network, options);
  internal::SetContext context{&network, options.filter_layer, options.extract_layer,
                               images,   options.objective,    TokensOf(network, options)};
  auto evaluator = internal::MakeNaiveEvaluator(context);
  FilterSearchOptions exact = options;  // the reference is the exact search
  exact.search = SearchMode::kExact;
  SetResult result =
      internal::GreedySearch(*evaluator, FilterChannels(network, options), exact, {});
  result.set = set;
  return result;
}

JointSearchResult NaiveJointSearch(Network& network, const FilterSearchOptions& options,
                                   const std::vector<Tensor>& images,
                                   const std::vector<CalibrationSet>& sets) {
  ValidateLayers(network, options);
  if (images.size() != sets.size()) throw Error("NaiveJointSearch: one image batch per set");
  std::vector<std::unique_ptr<internal::CandidateEvaluator>> evaluators;
  for (const Tensor& batch : images) {
    evaluators.push_back(
        internal::MakeNaiveEvaluator({&network, options.filter_layer, options.extract_layer, batch,
                                      options.objective, TokensOf(network, options)}));
  }
  FilterSearchOptions exact = options;  // the reference is the exact search
  exact.search = SearchMode::kExact;
  return internal::JointGreedySearch(
      [&](size_t i) -> internal::CandidateEvaluator& { return *evaluators[i]; },
      FilterChannels(network, options), exact, sets, {});
}

std::vector<double> NaiveValidationCurve(Network& network, const FilterSearchOptions& options,
                                         const SetResult& result,
                                         const std::vector<Tensor>& other_images) {
  ValidateLayers(network, options);
  std::vector<double> validation;
  for (const IterationRecord& record : result.curve) {
    const std::vector<int64_t> prefix(result.removal_order.begin(),
                                      result.removal_order.begin() + record.num_removed);
    double sum = 0;
    for (const Tensor& images : other_images) {
      sum += internal::MakeNaiveEvaluator({&network, options.filter_layer, options.extract_layer,
                                           images, options.objective, TokensOf(network, options)})
                 ->EvaluateSelection(prefix)
                 .objective;
    }
    validation.push_back(sum / static_cast<double>(other_images.size()));
  }
  return validation;
}

}  // namespace vprfilter
