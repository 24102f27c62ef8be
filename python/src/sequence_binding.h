#pragma once

// What the Localizer binding shares with match_sequences (bind_sequence.cc).

#include <pybind11/pybind11.h>

#include <cstdint>
#include <vector>

#include "vprfilter/sequence/seqslam.h"

namespace vprfilter::python {

namespace py = pybind11;

// A dict of SequenceOptions fields (ds, vmin, vmax, contrast_enhancement, contrast_window,
// uniqueness_window, placement as a string, num_threads) over the defaults, with `placement` as
// the default placement: the library's SequenceOptionsFromJson, whose Error names the key.
SequenceOptions SequenceOptionsFromPython(const py::dict& options, SequencePlacement placement);

// {status, matched, reference, score, uniqueness, velocity, top, top_scores}.
py::dict SequenceMatchToDict(const SequenceMatch& match);

// The matches as columns, one entry per query: status (list of str), matched, reference (-1
// without a match), score, uniqueness, velocity, and top / top_scores (queries x k, -1 / inf
// where a query has fewer).
py::dict SequenceMatchColumns(const std::vector<SequenceMatch>& matches, int64_t k);

}  // namespace vprfilter::python
