#pragma once

// Small helpers of the library's text parsers (index ranges, sizes, CSV fields).

#include <charconv>
#include <cstdint>
#include <optional>
#include <string>

namespace vprfilter::internal {

// `text` without leading and trailing blanks (spaces, tabs, line ends).
inline std::string Trim(const std::string& text) {
  const char* space = " \t\r\n";
  const size_t first = text.find_first_not_of(space);
  if (first == std::string::npos) return "";
  return text.substr(first, text.find_last_not_of(space) - first + 1);
}

// A whole-string decimal integer (no sign, spaces or trailing junk): std::stoll accepts "3x".
inline std::optional<int64_t> ParseInt(const std::string& text) {
  int64_t value = 0;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  if (ec != std::errc() || ptr != end || text.empty()) return std::nullopt;
  return value;
}

}  // namespace vprfilter::internal
