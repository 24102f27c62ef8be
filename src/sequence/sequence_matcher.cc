#include "vprfilter/sequence/sequence_matcher.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "sequence/trajectory_search.h"
#include "vprfilter/core/error.h"

namespace vprfilter {

struct SequenceMatcher::State {
  internal::Trajectories trajectories;
  internal::SearchWorkspace workspace;
  std::vector<const float*> rows;
};

SequenceMatcher::SequenceMatcher(int64_t num_references, const SequenceOptions& options, int64_t k)
    : refs_(num_references), options_(options), k_(k), running_min_(INFINITY) {
  options_.Check();
  if (options_.placement != SequencePlacement::kCausal) {
    throw Error(
        "SequenceOptions::placement must be causal for streaming: the original placement centres "
        "the sequence on the frame and needs the frames after it");
  }
  if (k < 0) throw Error(fmt::format("SequenceMatcher(k) must be >= 0, got {}", k));
  internal::CheckShape(0, refs_, options_, true);
  state_ = std::make_unique<State>();
  state_->trajectories = internal::MakeTrajectories(options_);
  stride_ = state_->trajectories.stride(refs_);
  ring_.resize(static_cast<size_t>((state_->trajectories.ds + 1) * stride_));
  state_->rows.resize(state_->trajectories.ds + 1);
}

SequenceMatcher::~SequenceMatcher() = default;
SequenceMatcher::SequenceMatcher(SequenceMatcher&&) noexcept = default;
SequenceMatcher& SequenceMatcher::operator=(SequenceMatcher&&) noexcept = default;

SequenceMatcher::SequenceMatcher(const SequenceMatcher& other)
    : refs_(other.refs_),
      options_(other.options_),
      k_(other.k_),
      stride_(other.stride_),
      frames_(other.frames_),
      running_min_(other.running_min_),
      ring_(other.ring_),
      state_(std::make_unique<State>(*other.state_)) {}

SequenceMatcher& SequenceMatcher::operator=(const SequenceMatcher& other) {
  if (this != &other) *this = SequenceMatcher(other);
  return *this;
}

void SequenceMatcher::Reset() {
  frames_ = 0;
  running_min_ = INFINITY;
}

SequenceMatch SequenceMatcher::Push(const float* distances, int64_t count) {
  if (count != refs_) {
    throw Error(
        fmt::format("SequenceMatcher::Push: frame {} has {} distances, expected {} (one "
                    "per reference)",
                    frames_, count, refs_));
  }
  internal::CheckFiniteRow(distances, refs_, frames_, "SequenceMatcher::Push");
  const internal::Trajectories& t = state_->trajectories;
  const int64_t slots = t.ds + 1;
  const int64_t frame = frames_++;
  float* row = ring_.data() + (frame % slots) * stride_;
  const float row_min = internal::PrepareRow(distances, refs_, options_, t, row);
  running_min_ = std::min(running_min_, row_min);
  if (frame < t.ds) {
    SequenceMatch m;
    m.query = frame;
    m.status = SequenceStatus::kNoSequence;
    return m;
  }
  for (int64_t step = 0; step <= t.ds; ++step) {
    state_->rows[step] = ring_.data() + ((frame - t.ds + step) % slots) * stride_;
  }
  // The same shift as the batch causal search: the smallest enhanced value seen so far.
  const double shift =
      options_.contrast_enhancement && std::isfinite(running_min_) ? running_min_ : 0.0;
  return internal::SearchSequence(state_->rows.data(), frame, refs_, shift, t, options_, k_,
                                  state_->workspace);
}

}  // namespace vprfilter
