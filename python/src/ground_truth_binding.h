#pragma once

#include <pybind11/pybind11.h>

#include <cstdint>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "vprfilter/evaluation/ground_truth.h"

namespace vprfilter::python {

namespace py = pybind11;

// vprfilter.GroundTruth: the relation plus where it came from, so that `evaluate` records the
// same "protocol.ground_truth" entry and uses the same default window as the CLI.
struct PyGroundTruth {
  GroundTruth truth;
  nlohmann::json source = nullptr;    // the CLI's protocol.ground_truth object
  std::optional<int64_t> tolerance;   // frame tolerance (default window) when built from one
  std::string what = "ground_truth";  // names the source in shape errors
};

// A GroundTruth object, or a dense 2-D bool/integer numpy array (references x queries, nonzero =
// true); TypeError/ValueError naming `argument` otherwise.
PyGroundTruth GroundTruthFromPython(const py::handle& obj, const std::string& argument);

}  // namespace vprfilter::python
