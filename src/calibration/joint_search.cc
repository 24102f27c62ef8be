#include "joint_search.h"

#include <algorithm>
#include <chrono>

#include "vprfilter/core/error.h"

namespace vprfilter::internal {

SummedEvaluator::SummedEvaluator(size_t sets, Select select)
    : sets_(sets),
      select_(std::move(select)),
      terms_(sets),
      best_single_(sets, 0.0),
      seconds_(sets, 0.0) {}

void SummedEvaluator::Evaluate(const std::vector<int64_t>& candidates,
                               std::vector<double>& scores) {
  scores.assign(candidates.size(), 0.0);
  std::vector<double> one;
  for (size_t i = 0; i < sets_; ++i) {
    const auto start = std::chrono::steady_clock::now();
    CandidateEvaluator& evaluator = select_(i);
    evaluator.SetBase(base_);
    evaluator.Evaluate(candidates, one);
    for (size_t j = 0; j < scores.size(); ++j) scores[j] += one[j];
    best_single_[i] = *std::max_element(one.begin(), one.end());
    seconds_[i] += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
}

ObjectiveTerms SummedEvaluator::EvaluateSelection(const std::vector<int64_t>& removed) {
  ObjectiveTerms sum;
  for (size_t i = 0; i < sets_; ++i) {
    const auto start = std::chrono::steady_clock::now();
    terms_[i] = select_(i).EvaluateSelection(removed);
    sum.objective += terms_[i].objective;
    sum.positive += terms_[i].positive;
    sum.negative += terms_[i].negative;
    seconds_[i] += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  return sum;
}

JointSearchResult JointGreedySearch(const SummedEvaluator::Select& select, int64_t channels,
                                    const FilterSearchOptions& options,
                                    const std::vector<CalibrationSet>& sets,
                                    const JointSearchHooks& hooks, CandidateScreen* screen) {
  const size_t n = sets.size();
  if (n == 0) throw Error("the joint search needs at least one calibration set");
  SummedEvaluator summed(n, select);
  JointSearchResult so_far;
  so_far.sets.resize(n);
  for (size_t i = 0; i < n; ++i) so_far.sets[i].set = sets[i];
  GreedyState resume;
  GreedyHooks greedy;
  if (hooks.resume) {
    so_far = *hooks.resume;
    const SetResult& joint = so_far.joint;
    bool fits = so_far.sets.size() == n;
    for (const SetResult& r : so_far.sets) fits = fits && r.curve.size() == joint.curve.size();
    if (!fits) throw Error("the joint search state to resume does not fit its calibration sets");
    resume = {joint.objective_unfiltered, joint.removal_order, joint.curve, joint.seconds};
    greedy.resume = &resume;
  }
  std::vector<double> seconds_before;
  for (const SetResult& r : so_far.sets) seconds_before.push_back(r.seconds);
  // The selection so far, the joint's for every set.
  auto finish = [&](const SetResult& joint) {
    so_far.joint = joint;
    for (size_t i = 0; i < n; ++i) {
      SetResult& r = so_far.sets[i];
      r.selected_channels = joint.selected_channels;
      r.best_iteration = joint.best_iteration;
      r.removal_order = joint.removal_order;
      r.seconds = seconds_before[i] + summed.seconds()[i];
    }
  };
  greedy.progress = hooks.progress;
  greedy.screen = screen;
  greedy.stop_after = hooks.stop_after;
  greedy.after_step = [&](const GreedyState& state) {
    if (state.curve.empty()) {  // J({})
      for (size_t i = 0; i < n; ++i) {
        so_far.sets[i].objective_unfiltered = summed.last_terms()[i].objective;
      }
      return;
    }
    for (size_t i = 0; i < n; ++i) {
      const ObjectiveTerms& t = summed.last_terms()[i];
      IterationRecord record;
      record.num_removed = state.curve.back().num_removed;
      record.objective = t.objective;
      record.positive_distance = t.positive;
      record.negative_distance = t.negative;
      record.best_single = summed.last_best_single()[i];
      so_far.sets[i].curve.push_back(record);
    }
    if (!hooks.checkpoint) return;
    SetResult joint;
    joint.objective_unfiltered = state.objective_unfiltered;
    joint.curve = state.curve;
    joint.removal_order = state.removed;
    joint.best_iteration = BestIteration(IterationScores(state.curve, options.score));
    joint.selected_channels.assign(
        state.removed.begin(),
        state.removed.begin() + state.curve[joint.best_iteration].num_removed);
    joint.seconds = state.seconds;
    finish(joint);
    hooks.checkpoint(so_far);
  };
  SetResult joint = GreedySearch(summed, channels, options, greedy);
  finish(joint);
  return so_far;
}

}  // namespace vprfilter::internal
