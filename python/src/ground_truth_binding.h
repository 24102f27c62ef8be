#pragma once

#include <pybind11/pybind11.h>

#include <cstdint>
#include <string>

#include <nlohmann/json.hpp>

#include "vprfilter/evaluation/ground_truth.h"

namespace vprfilter::python {

namespace py = pybind11;

// vprfilter.GroundTruth: the relation plus where it came from, so that `evaluate` records the
// same "protocol.ground_truth" entry and uses the same default window as the CLI.
struct PyGroundTruth {
  GroundTruth truth;
  nlohmann::json source = nullptr;    // GroundTruthSource::ToJson(), as in summary.json
  int64_t default_window = 10;        // DefaultQualityWindow of the source
  std::string what = "ground_truth";  // names the source in shape errors, as the library does
};

// A GroundTruth object, or a dense 2-D bool/integer numpy array (references x queries, nonzero =
// true); TypeError/ValueError naming `argument` otherwise.
PyGroundTruth GroundTruthFromPython(const py::handle& obj, const std::string& argument);

}  // namespace vprfilter::python
