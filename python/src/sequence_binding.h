#pragma once

// What the Localizer binding shares with match_sequences (bind_sequence.cc).

#include <pybind11/pybind11.h>

#include "vprfilter/sequence/seqslam.h"

namespace vprfilter::python {

namespace py = pybind11;

// A dict of SequenceOptions fields (ds, vmin, vmax, contrast_enhancement, contrast_window,
// uniqueness_window, placement as a string, num_threads) over the defaults, with `placement` as
// the default placement; Check()ed. TypeError for an unknown key.
SequenceOptions SequenceOptionsFromPython(const py::dict& options, SequencePlacement placement);

// {status, matched, reference, score, uniqueness, velocity, top, top_scores}.
py::dict SequenceMatchToDict(const SequenceMatch& match);

}  // namespace vprfilter::python
