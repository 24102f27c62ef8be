#pragma once

#include <pybind11/pybind11.h>

#include <string>

#include "vprfilter/evaluation/ground_truth_source.h"

namespace vprfilter::python {

namespace py = pybind11;

// vprfilter.GroundTruth is the library's RecordedGroundTruth: the relation plus where it came
// from, so that `evaluate` records the same "protocol.ground_truth" entry and uses the same
// default window as the CLI.

// A GroundTruth object, or a dense 2-D bool/integer numpy array (references x queries, nonzero =
// true); TypeError/ValueError naming `argument` otherwise.
RecordedGroundTruth GroundTruthFromPython(const py::handle& obj, const std::string& argument);

}  // namespace vprfilter::python
