#pragma once

// The library's option structs as Python objects, as pycolmap offers them:
//   o = vprfilter.LocalizerOptions(k=3, min_quality=0.5)   # every other field: the C++ default
//   loc = vprfilter.Localizer(d, db, options=o)             # or Localizer(d, db, k=3, ...)
// A function that takes an options object also takes its fields as keyword shortcuts, applied
// over `options` (or over the defaults). The defaults are those of the C++ structs, never
// written again here. An unknown keyword is a TypeError naming it and the known ones.

#include <pybind11/pybind11.h>

#include <map>
#include <string>

#include "vprfilter/facade/localizer.h"
#include "vprfilter/facade/place_database.h"

namespace vprfilter::python {

namespace py = pybind11;

// Old keyword -> its name now; a deprecated keyword still works for one release, with a
// DeprecationWarning naming the new one.
using DeprecatedKeywords = std::map<std::string, std::string>;

// `options` (None or an instance of the bound class T) copied, with `keywords` set on the copy as
// attributes (the fields, and the shortcuts the class defines); `what` names the call in errors.
template <class T>
T OptionsFrom(const py::object& options, const py::kwargs& keywords, const std::string& what,
              const DeprecatedKeywords& deprecated = {});

}  // namespace vprfilter::python
