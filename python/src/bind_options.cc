// vprfilter.IndexSearchOptions, PlaceSearchOptions, LocalizerOptions (options_binding.h).

#include <pybind11/stl.h>

#include <algorithm>
#include <optional>
#include <string>
#include <vector>

#include "numpy_convert.h"
#include "options_binding.h"
#include "renamed_keyword.h"
#include "sequence_binding.h"
#include "vprfilter/sequence/sequence_json.h"

namespace vprfilter::python {
namespace {

// The keywords a class takes: its fields, then its shortcuts (fields of a member).
std::vector<std::string> Keywords(const py::handle& type) {
  return type.attr("_keywords").cast<std::vector<std::string>>();
}

// Its fields only (what repr shows).
std::vector<std::string> Fields(const py::handle& type) {
  return type.attr("_fields").cast<std::vector<std::string>>();
}

std::string Joined(const std::vector<std::string>& names) {
  std::string text;
  for (const std::string& name : names) text += (text.empty() ? "" : ", ") + name;
  return text;
}

void ApplyKeywords(py::object& target, const py::kwargs& keywords, const std::string& what,
                   const DeprecatedKeywords& deprecated) {
  const std::vector<std::string> known = Keywords(py::type::handle_of(target));
  for (const auto& [key, value] : keywords) {
    std::string name = key.cast<std::string>();
    if (const auto old = deprecated.find(name); old != deprecated.end()) {
      WarnDeprecatedKeyword(what, name, old->second);
      name = old->second;
    }
    if (std::find(known.begin(), known.end(), name) == known.end()) {
      throw py::type_error(what + ": unexpected keyword '" + name + "' (options: " + Joined(known) +
                           ")");
    }
    try {
      target.attr(name.c_str()) = value;
    } catch (const py::error_already_set& e) {
      if (!e.matches(PyExc_TypeError)) throw;
      // pybind11's setter says only "incompatible function arguments": name the keyword.
      const py::object current = target.attr(name.c_str());
      throw py::type_error(what + ": keyword '" + name + "' cannot be " +
                           py::repr(value).cast<std::string>() + " (a value like its default, " +
                           py::repr(current).cast<std::string>() + ", expected)");
    }
  }
}

// repr from the keywords: "LocalizerOptions(k=5, window=10, ...)".
// The Python name of the bound class T ("LocalizerOptions").
template <class T>
std::string ClassName() {
  return py::str(py::type::of<T>().attr("__name__"));
}

template <class T>
std::string Repr(const T& options) {
  const py::object self = py::cast(options);
  std::string text;
  for (const std::string& name : Fields(py::type::handle_of(self))) {
    text += (text.empty() ? "" : ", ") + name + "=" +
            py::repr(self.attr(name.c_str())).cast<std::string>();
  }
  return py::type::handle_of(self).attr("__name__").cast<std::string>() + "(" + text + ")";
}

// A constructor from keywords (the fields, then the shortcuts) over the C++ defaults.
template <class T, class Class>
void DefineKeywordInit(Class& c, const std::vector<std::string>& fields,
                       const std::vector<std::string>& shortcuts = {}) {
  std::vector<std::string> keywords = fields;
  keywords.insert(keywords.end(), shortcuts.begin(), shortcuts.end());
  c.attr("_fields") = fields;
  c.attr("_keywords") = keywords;
  c.def(py::init([](const py::kwargs& keywords) {
          return OptionsFrom<T>(py::none(), keywords, ClassName<T>());
        }),
        "Every field is a keyword (see the class attributes); the others keep the C++ defaults.")
      .def("check", &T::Check, "Raises vprfilter.Error naming the field for a bad value.")
      .def("__repr__", &Repr<T>)
      .def("__copy__", [](const T& self) { return T(self); })
      .def("__eq__", [](const T& a, const T& b) { return Repr(a) == Repr(b); });
}

// A property of the outer struct forwarding to a field of its member.
#define VPRFILTER_FORWARD(cls, Outer, member, field, doc)    \
  cls.def_property(                                          \
      #field, [](const Outer& o) { return o.member.field; }, \
      [](Outer& o, const decltype(Outer{}.member.field) & v) { o.member.field = v; }, doc)

}  // namespace

template <class T>
T OptionsFrom(const py::object& options, const py::kwargs& keywords, const std::string& what,
              const DeprecatedKeywords& deprecated) {
  T base;
  if (!options.is_none()) {
    if (!py::isinstance<T>(options)) {
      throw py::type_error(what + ": options: expected a vprfilter." + ClassName<T>() + ", got " +
                           std::string(py::str(py::type::handle_of(options).attr("__name__"))));
    }
    base = options.cast<T>();
  }
  py::object copy = py::cast(base);
  ApplyKeywords(copy, keywords, what, deprecated);
  return copy.cast<T>();
}

template IndexSearchOptions OptionsFrom<IndexSearchOptions>(const py::object&, const py::kwargs&,
                                                            const std::string&,
                                                            const DeprecatedKeywords&);
template PlaceSearchOptions OptionsFrom<PlaceSearchOptions>(const py::object&, const py::kwargs&,
                                                            const std::string&,
                                                            const DeprecatedKeywords&);
template LocalizerOptions OptionsFrom<LocalizerOptions>(const py::object&, const py::kwargs&,
                                                        const std::string&,
                                                        const DeprecatedKeywords&);

void BindOptions(py::module_& m) {
  py::class_<IndexSearchOptions> index(
      m, "IndexSearchOptions", "Search parameters of an approximate index (docs/index.md).");
  index.def_readwrite("nprobe", &IndexSearchOptions::nprobe, "IVF: lists visited per query")
      .def_readwrite("ef_search", &IndexSearchOptions::ef_search, "HNSW: candidate list length")
      .def_readwrite("far_lists", &IndexSearchOptions::far_lists,
                     "IVF: farthest lists searched exactly for the quality's largest distance");
  DefineKeywordInit<IndexSearchOptions>(index, {"nprobe", "ef_search", "far_lists"});

  py::class_<PlaceSearchOptions> search(
      m, "PlaceSearchOptions",
      "How PlaceDatabase.search searches: k nearest references, the quality window (the "
      "authors' value by default), block size, distance, index parameters.");
  search.def_readwrite("k", &PlaceSearchOptions::k, "Nearest references returned per query")
      .def_readwrite("window", &PlaceSearchOptions::window,
                     "Quality exclusion window in reference frames (method.md 6)")
      .def_readwrite("block_size", &PlaceSearchOptions::block_size,
                     "References per matrix-product block")
      .def_property(
          "distance", [](const PlaceSearchOptions& o) { return std::string(ToString(o.distance)); },
          [](PlaceSearchOptions& o, const std::string& v) {
            o.distance = DistanceKindFromString(v);
          },
          "'cosine' (CNN descriptors) or 'sad' (seqslam-pixels)")
      .def_readwrite("index", &PlaceSearchOptions::index, "IndexSearchOptions");
  VPRFILTER_FORWARD(search, PlaceSearchOptions, index, nprobe, "index.nprobe");
  VPRFILTER_FORWARD(search, PlaceSearchOptions, index, ef_search, "index.ef_search");
  VPRFILTER_FORWARD(search, PlaceSearchOptions, index, far_lists, "index.far_lists");
  DefineKeywordInit<PlaceSearchOptions>(search, {"k", "window", "block_size", "distance", "index"},
                                        {"nprobe", "ef_search", "far_lists"});

  py::class_<LocalizerOptions> localizer(
      m, "LocalizerOptions",
      "How a Localizer answers: its search (k, window, index parameters; shortcuts of "
      "search.*), min_quality, and the optional causal sequence mode (a dict of "
      "match_sequences' options, {} for the defaults, or None).");
  localizer.def_readwrite("search", &LocalizerOptions::search, "PlaceSearchOptions")
      .def_readwrite("min_quality", &LocalizerOptions::min_quality,
                     "Accept a match when its quality is <= this (1 accepts all)")
      .def_property(
          "sequence",
          [](const LocalizerOptions& o) -> py::object {
            if (!o.sequence) return py::none();
            return JsonToPython(SequenceOptionsToJson(*o.sequence));
          },
          [](LocalizerOptions& o, const py::object& value) {
            if (value.is_none()) {
              o.sequence.reset();
            } else if (py::isinstance<py::dict>(value)) {
              o.sequence =
                  SequenceOptionsFromPython(value.cast<py::dict>(), SequencePlacement::kCausal);
            } else {
              throw py::type_error("sequence: expected a dict of sequence options or None");
            }
          },
          "None, or the causal sequence mode's options (a dict)");
  VPRFILTER_FORWARD(localizer, LocalizerOptions, search, k, "search.k");
  VPRFILTER_FORWARD(localizer, LocalizerOptions, search, window, "search.window");
  VPRFILTER_FORWARD(localizer, LocalizerOptions, search, block_size, "search.block_size");
  VPRFILTER_FORWARD(localizer, LocalizerOptions, search.index, nprobe, "search.index.nprobe");
  VPRFILTER_FORWARD(localizer, LocalizerOptions, search.index, ef_search, "search.index.ef_search");
  VPRFILTER_FORWARD(localizer, LocalizerOptions, search.index, far_lists, "search.index.far_lists");
  DefineKeywordInit<LocalizerOptions>(
      localizer, {"search", "min_quality", "sequence"},
      {"k", "window", "block_size", "nprobe", "ef_search", "far_lists"});
}

}  // namespace vprfilter::python
