#pragma once

// Online sequence matching: the causal placement of seqslam.h fed one query frame at a time.
// Each frame's answer uses only that frame and the ds before it, and equals (bitwise) what
// MatchSequences with placement kCausal gives for the same frame of the whole stream.

#include <cstdint>
#include <memory>
#include <vector>

#include "vprfilter/sequence/seqslam.h"

namespace vprfilter {

// Not thread-safe: one object follows one stream of frames.
class SequenceMatcher {
 public:
  // options.placement must be kCausal (the original placement needs future frames); Error naming
  // the field otherwise, for bad options, or for too few references.
  SequenceMatcher(int64_t num_references, const SequenceOptions& options, int64_t k = kDefaultK);
  ~SequenceMatcher();
  SequenceMatcher(const SequenceMatcher& other);  // copies the frames seen so far
  SequenceMatcher& operator=(const SequenceMatcher& other);
  SequenceMatcher(SequenceMatcher&&) noexcept;
  SequenceMatcher& operator=(SequenceMatcher&&) noexcept;

  // The next frame's distances to every reference (num_references values, finite; Error naming
  // the frame and reference otherwise). Returns that frame's match, query = its frame number since
  // the last Reset (status kNoSequence for the first ds frames).
  SequenceMatch Push(const float* distances, int64_t count);
  SequenceMatch Push(const std::vector<float>& distances) {
    return Push(distances.data(), static_cast<int64_t>(distances.size()));
  }

  // Forgets every frame (e.g. after the camera moved to an unrelated place).
  void Reset();

  int64_t frames() const { return frames_; }  // frames pushed since the last Reset
  int64_t num_references() const { return refs_; }
  const SequenceOptions& options() const { return options_; }

 private:
  int64_t refs_;
  SequenceOptions options_;
  int64_t k_;
  int64_t stride_ = 0;
  int64_t frames_ = 0;
  float running_min_;
  std::vector<float> ring_;  // ds + 1 padded rows; frame f lives in slot f % (ds + 1)
  // The trajectories and the search workspace, kept out of the header.
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace vprfilter
