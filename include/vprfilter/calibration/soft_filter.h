#pragma once

// The learned soft filter (method.md, "The learned soft filter"): a weight w_c = sigmoid(theta_c)
// per channel of the filter layer F, multiplied into F's output, trained by Adam on the summed
// triplet objective of all calibration sets through F -> E with an L1 budget term, its step size,
// budget weight and number of steps chosen by leave-one-set-out validation on the calibration
// sets. Thresholding the weights gives a hard filter under the greedy search's cap.

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "vprfilter/calibration/filter_search.h"
#include "vprfilter/core/callbacks.h"
#include "vprfilter/core/tensor.h"
#include "vprfilter/network/network.h"

namespace vprfilter {

// Every default is written here once; the CLI binds its flags to these fields.
struct SoftFilterOptions {
  // Adam step sizes on theta that the validation tries.
  std::vector<double> step_sizes = {0.2, 0.5};
  // Weights lambda of the budget term lambda * mean_c (1 - w_c) (the loss is in units of the
  // calibration sets' mean unfiltered positive distance) that the validation tries. 0 lets the
  // objective alone decide; larger values keep more maps.
  std::vector<double> penalties = {0.0, 0.1};
  // Adam steps of every validation run: the most steps the final training can take. (The
  // defaults fit 5 sets of SqueezeNet fire3 -> fire9 in a minute on 2 cores: each step is a
  // forward and a backward pass of every training set, docs/benchmarks.md.)
  int64_t max_steps = 10;
  // The held-out objective is measured at step 0 and every this many steps.
  int64_t validation_interval = 2;
  // w_c at step 0 (theta_c = logit of it), plus seeded normal noise of this standard deviation
  // on theta (so that equal channels do not move in lockstep).
  double initial_weight = 0.95;
  double initial_jitter = 0.01;
  // Seeds the noise, the minibatches (sets_per_step) and, with more sets than max_folds, the
  // assignment of sets to folds.
  uint64_t seed = 1;
  // Leave-one-set-out with up to this many sets; with more, this many folds of about equal size.
  int64_t max_folds = 5;
  // The hard filter: the maps with w_c below this, lowest first, at most floor(cap * C) of them
  // (FilterSearchOptions::cap).
  double hard_threshold = 0.5;
  // Calibration sets of the same image count stacked along the batch of one pass through F -> E.
  // 1: each set a pass of its own, the fastest measured (SqueezeNet fire3 -> fire9, 5 sets of 7
  // images: 0.29 s a step against 0.44 s with all 5 in one pass).
  int64_t sets_per_pass = 1;
  // Each Adam step on a seeded draw of this many of its training sets (a minibatch; 0 = all):
  // with many sets a step then costs as much as with few (50 Nordland sets in minutes). Runs
  // with at most this many training sets use all of them in every step.
  int64_t sets_per_step = 10;

  // Error naming the field: no step size or penalty, a step size <= 0, a negative penalty,
  // max_steps < 1, validation_interval < 1, initial_weight outside (0, 1), initial_jitter < 0,
  // max_folds < 2, hard_threshold outside [0, 1], sets_per_pass < 1, sets_per_step < 0.
  void Check() const;
};

// One (step size, penalty) of the validation.
struct SoftValidationRun {
  double step_size = 0, penalty = 0;
  std::vector<int64_t> steps;  // 0, validation_interval, ..., max_steps
  // Per step: mean over the folds of the held-out sets' objective gain J(w_t) - J(1), in units of
  // the mean unfiltered positive distance.
  std::vector<double> held_out_gain;
};

// The final training's state after `step` Adam steps.
struct SoftTrainingStep {
  int64_t step = 0;
  double loss = 0;       // -mean_i J_i / unit + penalty * mean_c (1 - w_c)
  double objective = 0;  // mean_i J_i / unit over the step's sets (the last record: all sets)
  double budget = 0;     // mean_c (1 - w_c)
  int64_t below_threshold = 0;  // channels with w_c < hard_threshold
};

struct SoftFilterResult {
  std::vector<float> weights;  // w_c, one per channel of F
  // The validation's choice: the step size, penalty and step with the largest held-out gain (the
  // first run, then its earliest step, on ties); steps 0 keeps the initial weights.
  double step_size = 0, penalty = 0;
  int64_t steps = 0;
  double held_out_gain = 0;
  int64_t folds = 0;
  double objective_unit = 0;  // mean unfiltered positive distance of all sets
  std::vector<SoftValidationRun> validation;
  std::vector<SoftTrainingStep> curve;  // the final training: steps + 1 records, from step 0
  // ThresholdSoftFilter(weights, hard_threshold, cap): the soft-hard filter, weakest first.
  double hard_threshold = 0.5;
  std::vector<int64_t> hard_removed_channels;
  double validation_seconds = 0, training_seconds = 0;
};

// The channels with weights[c] < threshold in ascending order of weight (then index), at most
// floor(cap * C) of them.
std::vector<int64_t> ThresholdSoftFilter(const std::vector<float>& weights, double threshold,
                                         double cap);

// The objective of the soft filter on calibration sets, and its gradient with respect to theta:
// one forward and one backward pass through F -> E per set (InputGradient). Built once for the
// sets' images, whose F activations it keeps.
class SoftFilterObjective {
 public:
  // search: F, E, the objective's distance and the token layout. set_images[i]: set i's images
  // (query, reference, negatives; FilterSearch::Run's layout). sets_per_pass: as
  // SoftFilterOptions::sets_per_pass.
  SoftFilterObjective(Network& network, const FilterSearchOptions& search,
                      const std::vector<Tensor>& set_images, int64_t sets_per_pass = 1);
  ~SoftFilterObjective();
  SoftFilterObjective(const SoftFilterObjective&) = delete;
  SoftFilterObjective& operator=(const SoftFilterObjective&) = delete;

  int64_t channels() const;
  size_t sets() const;

  struct Value {
    double objective = 0;          // sum over the sets of J_i
    double positive_distance = 0;  // sum over the sets of d(q, r)
  };
  // At w = sigmoid(theta) (C values): the sums over `sets` (indices into set_images), and
  // d(sum J_i) / d theta into `gradient` (resized to C) when it is not null.
  Value Evaluate(const std::vector<double>& theta, const std::vector<size_t>& sets,
                 std::vector<double>* gradient);
  // At the weights w directly (forward passes only).
  Value EvaluateWeights(const std::vector<float>& weights, const std::vector<size_t>& sets);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// What TrainSoftFilter reports: `done` of `total` Adam steps (validation runs and the final
// training together), `phase` saying which ("validation: step size 0.05, penalty 0, fold 2/5"
// or "training").
struct SoftFilterProgress {
  int64_t done = 0, total = 0;
  std::string phase;
};

struct SoftFilterHooks {
  std::function<void(const SoftFilterProgress&)> progress;  // after every step; empty: none
  // Asked after every step; true stops the training with Stopped. Empty: never.
  StopCallback should_stop;
};

// The whole training: the validation over options' grid, then Adam on all sets with its choice.
// Deterministic for a given thread count (NetworkOptions::num_threads).
SoftFilterResult TrainSoftFilter(Network& network, const FilterSearchOptions& search,
                                 const SoftFilterOptions& options,
                                 const std::vector<Tensor>& set_images,
                                 const SoftFilterHooks& hooks = {});

}  // namespace vprfilter
