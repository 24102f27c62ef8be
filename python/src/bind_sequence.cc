// Sequence matching (include/vprfilter/sequence/, docs/sequence.md): match_sequences on a
// distance matrix, and the options dict the Localizer's sequence mode takes.

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <string>

#include <fmt/format.h>

#include "bindings.h"
#include "numpy_convert.h"
#include "renamed_keyword.h"
#include "sequence_binding.h"
#include "vprfilter/sequence/seqslam.h"
#include "vprfilter/sequence/sequence_json.h"

namespace vprfilter::python {

SequenceOptions SequenceOptionsFromPython(const py::dict& options, SequencePlacement placement) {
  SequenceOptions base;
  base.placement = placement;
  return SequenceOptionsFromJson(PythonToJson(options, "sequence"), "sequence", base);
}

py::dict SequenceMatchToDict(const SequenceMatch& s) {
  py::dict d;
  d["status"] = ToString(s.status);
  d["matched"] = s.matched();
  d["reference"] = s.reference;
  d["score"] = s.score;
  d["uniqueness"] = s.uniqueness;
  d["velocity"] = s.velocity;
  d["top"] = s.top;
  d["top_scores"] = s.top_scores;
  return d;
}

py::dict SequenceMatchColumns(const std::vector<SequenceMatch>& matches, int64_t k) {
  // Columns, one entry per query; top is Q x k with -1 (score inf) where a query has none.
  const auto queries = static_cast<int64_t>(matches.size());
  std::vector<int64_t> reference(queries), top(queries * k, -1);
  std::vector<double> score(queries, NAN), uniqueness(queries, NAN), velocity(queries, NAN);
  std::vector<float> top_scores(queries * k, INFINITY);
  std::vector<uint8_t> matched(queries);
  py::list status;
  for (int64_t q = 0; q < queries; ++q) {
    const SequenceMatch& m = matches[q];
    status.append(ToString(m.status));
    matched[q] = m.matched();
    reference[q] = m.reference;
    if (!m.matched()) continue;
    score[q] = m.score;
    uniqueness[q] = m.uniqueness;
    velocity[q] = m.velocity;
    const auto n = std::min<int64_t>(k, static_cast<int64_t>(m.top.size()));
    std::copy(m.top.begin(), m.top.begin() + n, top.begin() + q * k);
    std::copy(m.top_scores.begin(), m.top_scores.begin() + n, top_scores.begin() + q * k);
  }
  py::dict out;
  out["status"] = status;
  out["matched"] = py::array_t<bool>(queries, reinterpret_cast<const bool*>(matched.data()));
  out["reference"] = VectorToNumpy(std::move(reference), {queries});
  out["score"] = VectorToNumpy(std::move(score), {queries});
  out["uniqueness"] = VectorToNumpy(std::move(uniqueness), {queries});
  out["velocity"] = VectorToNumpy(std::move(velocity), {queries});
  out["top"] = VectorToNumpy(std::move(top), {queries, k});
  out["top_scores"] = VectorToNumpy(std::move(top_scores), {queries, k});
  return out;
}

namespace {

py::dict MatchSequencesPython(const py::object& distances, const std::optional<int64_t>& k_given,
                              const std::optional<int64_t>& top_n, const py::kwargs& kwargs) {
  const int64_t k = RenamedKeyword("match_sequences", "k", k_given, kDefaultK, "top_n", top_n);
  const auto d = RequireFloat32(distances, "distances", 2, "queries x references");
  const SequenceOptions options = SequenceOptionsFromPython(kwargs, SequencePlacement::kOriginal);
  const int64_t queries = d.shape(0), refs = d.shape(1);
  std::vector<SequenceMatch> matches;
  {
    py::gil_scoped_release release;
    Tensor matrix({queries, refs}, std::vector<float>(d.data(), d.data() + queries * refs));
    matches = MatchSequences(matrix, options, k);
  }
  py::dict out = SequenceMatchColumns(matches, std::min(k, refs));
  out["options"] = JsonToPython(SequenceOptionsToJson(options));
  return out;
}

}  // namespace

void BindSequence(py::module_& m) {
  const SequenceOptions d;  // the keyword defaults, OpenSeqSLAM's
  const auto flag = [](bool value) { return value ? "True" : "False"; };
  static const std::string doc = fmt::format(
      "SeqSLAM sequence matching with OpenSeqSLAM's semantics (docs/sequence.md) on a float32 "
      "queries x references distance matrix whose queries are consecutive frames. Keyword "
      "options (defaults OpenSeqSLAM's): ds={}, vmin={}, vmax={}, contrast_enhancement={}, "
      "contrast_window={}, uniqueness_window={}, placement='original' or 'causal', "
      "num_threads={}. Returns a dict of per-query columns: status, matched, reference (-1 "
      "without a match), score, uniqueness (lower = more distinctive), velocity, top and "
      "top_scores (queries x k, default k={}), and options. top_n: the deprecated name of k.",
      d.ds, d.vmin, d.vmax, flag(d.contrast_enhancement), d.contrast_window, d.uniqueness_window,
      d.num_threads, kDefaultK);
  m.def("match_sequences", &MatchSequencesPython, py::arg("distances"), py::kw_only(),
        py::arg("k") = py::none(), py::arg("top_n") = py::none(), doc.c_str());
}

}  // namespace vprfilter::python
