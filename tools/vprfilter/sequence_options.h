#pragma once

// The sequence-matching flags (docs/sequence.md) shared by `sequence` and, with --sequence, by
// `match` and `localize`: each is bound to its SequenceOptions field, whose default --help shows.

#include <string>

#include <CLI/CLI.hpp>

#include "vprfilter/sequence/seqslam.h"

namespace vprfilter::cli {

struct SequenceFlags {
  SequenceOptions options;
  std::string placement = ToString(SequenceOptions{}.placement);
  bool no_contrast_enhancement = false;

  // The options the flags give (placement parsed; Check()ed).
  SequenceOptions ToOptions() const;
};

// Adds --ds, --vmin, --vmax, --contrast-window, --no-contrast-enhancement, --uniqueness-window
// and --placement (in the group "Sequence matching (docs/sequence.md)").
void AddSequenceFlags(CLI::App& command, SequenceFlags& flags);

// For commands where they only apply with `enabling_flag` (match, localize): Error naming the
// first sequence flag given without it.
void RequireSequenceFlag(const CLI::App& command, bool enabled, const std::string& enabling_flag);

}  // namespace vprfilter::cli
