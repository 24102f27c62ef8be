#include "vprfilter/core/index_range.h"

#include <fmt/format.h>

#include "core/text_fields.h"
#include "vprfilter/core/error.h"

namespace vprfilter {

IndexRange ParseIndexRange(const std::string& text, const std::string& what) {
  const std::string usage = what + " \"" + text +
                            "\": expected START:STEP:END, START:END or one index (non-negative "
                            "integers, END included, e.g. 1470:5:1715)";
  std::vector<std::string> parts;
  for (size_t begin = 0;;) {
    const size_t colon = text.find(':', begin);
    parts.push_back(internal::Trim(text.substr(begin, colon - begin)));
    if (colon == std::string::npos) break;
    begin = colon + 1;
  }
  if (parts.size() > 3) throw Error(usage);
  std::vector<int64_t> values;
  for (const std::string& part : parts) {
    const auto value = internal::ParseInt(part);
    if (!value) throw Error(usage);
    values.push_back(*value);
  }
  IndexRange range;
  range.start = values.front();
  range.end = values.back();
  range.step = values.size() == 3 ? values[1] : 1;
  if (range.start < 0) throw Error(usage);
  if (range.step < 1) throw Error(what + " \"" + text + "\": the step must be positive");
  if (range.end < range.start) {
    throw Error(what + " \"" + text + "\": END is smaller than START (the range is empty)");
  }
  return range;
}

std::vector<int64_t> Expand(const IndexRange& range) {
  if (range.step < 1) throw Error("index range with a non-positive step");
  std::vector<int64_t> values;
  // Step by subtraction so a range ending near INT64_MAX cannot overflow.
  for (int64_t v = range.start; v <= range.end; v += range.step) {
    values.push_back(v);
    if (range.end - v < range.step) break;
  }
  return values;
}

std::vector<int64_t> SelectQueryIndices(const std::string& range, int64_t count,
                                        const std::string& what) {
  if (range.empty()) {
    std::vector<int64_t> all(static_cast<size_t>(count));
    for (int64_t i = 0; i < count; ++i) all[static_cast<size_t>(i)] = i;
    return all;
  }
  std::vector<int64_t> indices = Expand(ParseIndexRange(range, what));
  if (indices.back() >= count) {
    throw Error(fmt::format("{} {}: index {} is outside the {} queries (0..{})", what, range,
                            indices.back(), count, count - 1));
  }
  return indices;
}

}  // namespace vprfilter
