#pragma once

// Index ranges as the CLI, Python and the experiment config write them ("1470:5:1715"), parsed
// here once for every caller: calibration queries, negative ranges, evaluated query subsets.

#include <cstdint>
#include <string>
#include <vector>

namespace vprfilter {

// A MATLAB-style index range START:STEP:END with END included when it is reached:
// 1470:5:1715 is 1470, 1475, ..., 1715 (50 values); 0:3:7 is 0, 3, 6.
struct IndexRange {
  int64_t start = 0;
  int64_t step = 1;
  int64_t end = 0;
};

// Parses "S:T:E", "S:E" (step 1) or "S" (one index). Indices are non-negative, the step positive
// and S <= E. Errors name `what` (the field, e.g. "CalibrateOptions::calib") and the text.
IndexRange ParseIndexRange(const std::string& text, const std::string& what);

// The values of the range in increasing order.
std::vector<int64_t> Expand(const IndexRange& range);

// The indices a subset "S:T:E" selects of `count` items (empty text: all of 0..count-1). Error
// naming `what` when the text does not parse or an index is >= count.
std::vector<int64_t> SelectQueryIndices(const std::string& range, int64_t count,
                                        const std::string& what);

}  // namespace vprfilter
