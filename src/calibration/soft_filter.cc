// TrainSoftFilter: Adam on theta, the leave-one-set-out validation of its settings, and the
// threshold into a hard filter (method.md, "The learned soft filter").

#include "vprfilter/calibration/soft_filter.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>
#include <random>

#include <fmt/format.h>

#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

using Clock = std::chrono::steady_clock;

// Adam's constants (Kingma & Ba's defaults).
constexpr double kBeta1 = 0.9, kBeta2 = 0.999, kEpsilon = 1e-8;

double Sigmoid(double t) { return 1.0 / (1.0 + std::exp(-t)); }

std::vector<float> WeightsOf(const std::vector<double>& theta) {
  std::vector<float> w(theta.size());
  for (size_t c = 0; c < theta.size(); ++c) w[c] = static_cast<float>(Sigmoid(theta[c]));
  return w;
}

double Budget(const std::vector<double>& theta) {
  double sum = 0;
  for (double t : theta) sum += 1.0 - Sigmoid(t);
  return sum / static_cast<double>(theta.size());
}

// theta at step 0: logit(initial_weight) plus the seeded noise.
std::vector<double> InitialTheta(int64_t channels, const SoftFilterOptions& o) {
  std::mt19937_64 rng(o.seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  const double logit = std::log(o.initial_weight / (1.0 - o.initial_weight));
  std::vector<double> theta(channels);
  for (double& t : theta) t = logit + o.initial_jitter * noise(rng);
  return theta;
}

// Adam on loss(theta) = -sum_i J_i / (n unit) + penalty * mean_c (1 - w_c), each step on all the
// sets or on a seeded draw of sets_per_step of them (a minibatch).
class AdamRun {
 public:
  AdamRun(SoftFilterObjective& objective, std::vector<size_t> sets, double unit, double step_size,
          double penalty, std::vector<double> theta, int64_t sets_per_step, uint64_t seed)
      : objective_(objective),
        sets_(std::move(sets)),
        batch_(sets_per_step > 0 && static_cast<size_t>(sets_per_step) < sets_.size()
                   ? static_cast<size_t>(sets_per_step)
                   : sets_.size()),
        scale_(1.0 / (unit * static_cast<double>(batch_))),
        step_size_(step_size),
        penalty_(penalty),
        theta_(std::move(theta)),
        m_(theta_.size(), 0.0),
        v_(theta_.size(), 0.0),
        rng_(seed) {}

  // One step; returns mean_i J_i / unit over the step's sets at the theta before the step.
  double Step() {
    std::vector<size_t> step_sets = sets_;
    if (batch_ < sets_.size()) {
      // A partial Fisher-Yates draw, then ascending (the order of the passes).
      for (size_t k = 0; k < batch_; ++k) {
        std::uniform_int_distribution<size_t> pick(k, step_sets.size() - 1);
        std::swap(step_sets[k], step_sets[pick(rng_)]);
      }
      step_sets.resize(batch_);
      std::sort(step_sets.begin(), step_sets.end());
    }
    std::vector<double> gradient;
    const SoftFilterObjective::Value value = objective_.Evaluate(theta_, step_sets, &gradient);
    const double channels = static_cast<double>(theta_.size());
    ++t_;
    const double correction1 = 1.0 - std::pow(kBeta1, static_cast<double>(t_));
    const double correction2 = 1.0 - std::pow(kBeta2, static_cast<double>(t_));
    for (size_t c = 0; c < theta_.size(); ++c) {
      const double w = Sigmoid(theta_[c]);
      // d loss / d theta: the objective's part, and d(penalty mean(1 - w))/d theta.
      const double g = -scale_ * gradient[c] - penalty_ * w * (1.0 - w) / channels;
      m_[c] = kBeta1 * m_[c] + (1.0 - kBeta1) * g;
      v_[c] = kBeta2 * v_[c] + (1.0 - kBeta2) * g * g;
      theta_[c] -= step_size_ * (m_[c] / correction1) / (std::sqrt(v_[c] / correction2) + kEpsilon);
    }
    return value.objective * scale_;
  }

  const std::vector<double>& theta() const { return theta_; }

 private:
  SoftFilterObjective& objective_;
  std::vector<size_t> sets_;
  size_t batch_;
  double scale_, step_size_, penalty_;
  std::vector<double> theta_, m_, v_;
  std::mt19937_64 rng_;
  int64_t t_ = 0;
};

// Leave-one-set-out folds, or max_folds folds of a seeded permutation of the sets.
std::vector<std::vector<size_t>> Folds(size_t sets, const SoftFilterOptions& o) {
  std::vector<size_t> order(sets);
  std::iota(order.begin(), order.end(), 0);
  const size_t folds = std::min(sets, static_cast<size_t>(o.max_folds));
  if (folds < sets) std::shuffle(order.begin(), order.end(), std::mt19937_64(o.seed));
  std::vector<std::vector<size_t>> out(folds);
  for (size_t k = 0; k < sets; ++k) out[k % folds].push_back(order[k]);
  for (auto& fold : out) std::sort(fold.begin(), fold.end());
  return out;
}

std::vector<size_t> AllBut(size_t sets, const std::vector<size_t>& held_out) {
  std::vector<size_t> out;
  for (size_t i = 0; i < sets; ++i) {
    if (!std::binary_search(held_out.begin(), held_out.end(), i)) out.push_back(i);
  }
  return out;
}

}  // namespace

void SoftFilterOptions::Check() const {
  if (step_sizes.empty()) throw Error("SoftFilterOptions::step_sizes needs at least one value");
  if (penalties.empty()) throw Error("SoftFilterOptions::penalties needs at least one value");
  for (double s : step_sizes) {
    if (!(s > 0) || !std::isfinite(s)) {
      throw Error(fmt::format("SoftFilterOptions::step_sizes must be > 0, got {}", s));
    }
  }
  for (double p : penalties) {
    if (!(p >= 0) || !std::isfinite(p)) {
      throw Error(fmt::format("SoftFilterOptions::penalties must be >= 0, got {}", p));
    }
  }
  if (max_steps < 1) {
    throw Error(fmt::format("SoftFilterOptions::max_steps must be >= 1, got {}", max_steps));
  }
  if (validation_interval < 1) {
    throw Error(fmt::format("SoftFilterOptions::validation_interval must be >= 1, got {}",
                            validation_interval));
  }
  if (!(initial_weight > 0 && initial_weight < 1)) {
    throw Error(
        fmt::format("SoftFilterOptions::initial_weight must be in (0, 1), got {}", initial_weight));
  }
  if (!(initial_jitter >= 0)) {
    throw Error(
        fmt::format("SoftFilterOptions::initial_jitter must be >= 0, got {}", initial_jitter));
  }
  if (max_folds < 2) {
    throw Error(fmt::format("SoftFilterOptions::max_folds must be >= 2, got {}", max_folds));
  }
  if (sets_per_step < 0) {
    throw Error(
        fmt::format("SoftFilterOptions::sets_per_step must be >= 0, got {}", sets_per_step));
  }
  if (sets_per_pass < 1) {
    throw Error(
        fmt::format("SoftFilterOptions::sets_per_pass must be >= 1, got {}", sets_per_pass));
  }
  if (!(hard_threshold >= 0 && hard_threshold <= 1)) {
    throw Error(
        fmt::format("SoftFilterOptions::hard_threshold must be in [0, 1], got {}", hard_threshold));
  }
}

std::vector<int64_t> ThresholdSoftFilter(const std::vector<float>& weights, double threshold,
                                         double cap) {
  std::vector<int64_t> below;
  for (size_t c = 0; c < weights.size(); ++c) {
    if (weights[c] < threshold) below.push_back(static_cast<int64_t>(c));
  }
  std::stable_sort(below.begin(), below.end(),
                   [&](int64_t a, int64_t b) { return weights[a] < weights[b]; });
  const auto most = static_cast<size_t>(std::floor(cap * static_cast<double>(weights.size())));
  if (below.size() > most) below.resize(most);
  return below;
}

SoftFilterResult TrainSoftFilter(Network& network, const FilterSearchOptions& search,
                                 const SoftFilterOptions& options,
                                 const std::vector<Tensor>& set_images,
                                 const SoftFilterHooks& hooks) {
  options.Check();
  if (set_images.size() < 2) {
    throw Error(
        "the soft filter's leave-one-set-out validation needs at least 2 calibration sets, got " +
        std::to_string(set_images.size()));
  }
  if (!(search.cap >= 0 && search.cap <= 1)) {
    throw Error(fmt::format("FilterSearchOptions::cap must be in [0, 1], got {}", search.cap));
  }
  SoftFilterObjective objective(network, search, set_images, options.sets_per_pass);
  const size_t n = set_images.size();
  const int64_t channels = objective.channels();
  std::vector<size_t> all(n);
  std::iota(all.begin(), all.end(), 0);

  SoftFilterResult result;
  result.hard_threshold = options.hard_threshold;
  // The unit: the mean unfiltered positive distance, so that penalties mean the same on every
  // network and layer.
  const std::vector<float> ones(channels, 1.0f);
  std::vector<double> unfiltered(n);
  double positive = 0;
  for (size_t i = 0; i < n; ++i) {
    const SoftFilterObjective::Value v = objective.EvaluateWeights(ones, {i});
    unfiltered[i] = v.objective;
    positive += v.positive_distance;
  }
  result.objective_unit = positive / static_cast<double>(n);
  if (!(result.objective_unit > 0)) {
    throw Error("the soft filter's calibration sets have a zero mean positive distance at '" +
                search.extract_layer + "' (the query and reference descriptors are identical)");
  }
  const double unit = result.objective_unit;

  const std::vector<std::vector<size_t>> folds = Folds(n, options);
  result.folds = static_cast<int64_t>(folds.size());
  const std::vector<double> theta0 = InitialTheta(channels, options);
  const size_t runs = options.step_sizes.size() * options.penalties.size();
  SoftFilterProgress progress;
  progress.total = static_cast<int64_t>(runs * folds.size()) * options.max_steps;
  const auto report = [&](std::string phase) {
    ++progress.done;
    progress.phase = std::move(phase);
    if (hooks.progress) hooks.progress(progress);
    if (StopRequested(hooks.should_stop)) {
      throw Stopped("soft filter calibration stopped as asked after " +
                    std::to_string(progress.done) + " steps");
    }
  };

  // The validation: per (step size, penalty) and fold, Adam on the other sets, the held-out
  // sets' objective every validation_interval steps.
  const auto validation_start = Clock::now();
  std::vector<int64_t> steps;
  for (int64_t s = 0; s <= options.max_steps; s += options.validation_interval) steps.push_back(s);
  if (steps.back() != options.max_steps) steps.push_back(options.max_steps);
  double best = -INFINITY;
  for (double step_size : options.step_sizes) {
    for (double penalty : options.penalties) {
      SoftValidationRun run;
      run.step_size = step_size;
      run.penalty = penalty;
      run.steps = steps;
      run.held_out_gain.assign(steps.size(), 0.0);
      for (size_t k = 0; k < folds.size(); ++k) {
        const std::vector<size_t>& held_out = folds[k];
        double held_unfiltered = 0;
        for (size_t i : held_out) held_unfiltered += unfiltered[i];
        AdamRun adam(objective, AllBut(n, held_out), unit, step_size, penalty, theta0,
                     options.sets_per_step, options.seed + 1 + k);
        const std::string phase = fmt::format("validation: step size {}, penalty {}, fold {}/{}",
                                              step_size, penalty, k + 1, folds.size());
        size_t next = 0;
        for (int64_t s = 0;; ++s) {
          if (next < steps.size() && steps[next] == s) {
            const double held =
                objective.EvaluateWeights(WeightsOf(adam.theta()), held_out).objective;
            // The mean gain per held-out set, averaged over the folds.
            run.held_out_gain[next] += (held - held_unfiltered) /
                                       (unit * static_cast<double>(held_out.size())) /
                                       static_cast<double>(folds.size());
            ++next;
          }
          if (s == options.max_steps) break;
          adam.Step();
          report(phase);
        }
      }
      for (size_t j = 0; j < steps.size(); ++j) {
        if (run.held_out_gain[j] > best) {
          best = run.held_out_gain[j];
          result.step_size = step_size;
          result.penalty = penalty;
          result.steps = steps[j];
        }
      }
      result.validation.push_back(std::move(run));
    }
  }
  result.held_out_gain = best;
  result.validation_seconds =
      std::chrono::duration<double>(Clock::now() - validation_start).count();

  // The final training on all sets with the validation's choice.
  const auto training_start = Clock::now();
  progress.total += result.steps;
  AdamRun adam(objective, all, unit, result.step_size, result.penalty, theta0,
               options.sets_per_step, options.seed);
  // Record k: the state after k steps (record 0 the initial weights).
  const auto record = [&](int64_t k, double objective_value) {
    SoftTrainingStep r;
    r.step = k;
    r.objective = objective_value;
    r.budget = Budget(adam.theta());
    r.loss = -r.objective + result.penalty * r.budget;
    const std::vector<float> w = WeightsOf(adam.theta());
    r.below_threshold =
        std::count_if(w.begin(), w.end(), [&](float x) { return x < options.hard_threshold; });
    return r;
  };
  for (int64_t s = 0; s < result.steps; ++s) {
    SoftTrainingStep before = record(s, 0.0);
    before.objective = adam.Step();
    before.loss = -before.objective + result.penalty * before.budget;
    result.curve.push_back(before);
    report("training");
  }
  result.weights = WeightsOf(adam.theta());
  result.curve.push_back(record(
      result.steps,
      objective.EvaluateWeights(result.weights, all).objective / (unit * static_cast<double>(n))));
  result.training_seconds = std::chrono::duration<double>(Clock::now() - training_start).count();
  result.hard_removed_channels =
      ThresholdSoftFilter(result.weights, options.hard_threshold, search.cap);
  return result;
}

}  // namespace vprfilter
