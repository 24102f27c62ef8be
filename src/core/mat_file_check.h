#pragma once

// Internal: a structural check of a MATLAB v5 .mat file before matio reads it. matio trusts the
// byte counts in the file's element tags and allocates what they declare, so one corrupt tag
// asks for gigabytes (found by fuzzing, tests/fuzz/fuzz_mat.cc). Every element's declared size
// must fit inside the element (or the file) holding it.

#include <string>

namespace vprfilter::internal {

// Walks the data elements of a v5 file, and the sub-elements of its (uncompressed) matrices,
// down to a nesting depth of 32. Error naming `what` (e.g. "ground truth <path>") and the
// offset of the first element that claims more bytes than its container holds. Files of other
// versions (v7.3 is HDF5, v4 has no header) and the inside of compressed elements are matio's to
// check.
void CheckMatElementSizes(const std::string& path, const std::string& what);

}  // namespace vprfilter::internal
