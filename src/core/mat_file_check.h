#pragma once

// Internal: a structural check of a MATLAB v5 .mat file before matio reads it. matio trusts the
// byte counts in the file's element tags and allocates what they declare, so one corrupt tag
// asks for gigabytes (found by fuzzing, tests/fuzz/fuzz_mat.cc). Every element's declared size
// must fit inside the element (or the file) holding it.

#include <string>

namespace vprfilter::internal {

// Walks the data elements of a v5 file, the sub-elements of its matrices and the elements inside
// compressed ones (inflated with zlib: the first 64 KiB are walked, the rest only counted), down
// to a nesting depth of 32. A dense matrix must also have room for its declared dimensions' product
// of elements. Error naming `what` (e.g. "ground truth <path>") and the offset (in the file, or in
// the inflated element) of the first element claiming more than its container holds. v7.3 files
// (HDF5) pass to matio unchecked; anything else (a v4 file, no header) is an Error.
void CheckMatElementSizes(const std::string& path, const std::string& what);

}  // namespace vprfilter::internal
