#include "vprfilter/calibration/calibration_set.h"

#include <fstream>
#include <limits>
#include <set>
#include <utility>

#include "core/text_fields.h"
#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

using internal::ParseInt;
using internal::Trim;

std::vector<std::string> SplitCommas(const std::string& line) {
  std::vector<std::string> fields;
  size_t begin = 0;
  for (;;) {
    const size_t comma = line.find(',', begin);
    fields.push_back(Trim(line.substr(begin, comma - begin)));
    if (comma == std::string::npos) return fields;
    begin = comma + 1;
  }
}

// Rows of a CSV file with their 1-based line numbers; blank lines are skipped.
std::vector<std::pair<int64_t, std::vector<std::string>>> ReadCsvRows(const std::string& path,
                                                                      const std::string& what) {
  std::ifstream in(path);
  if (!in) throw Error("cannot open " + what + " " + path);
  std::vector<std::pair<int64_t, std::vector<std::string>>> rows;
  std::string line;
  for (int64_t number = 1; std::getline(in, line); ++number) {
    if (Trim(line).empty()) continue;
    rows.emplace_back(number, SplitCommas(line));
  }
  return rows;
}

// Non-negative integer field `field` of a CSV row; Error naming the place otherwise.
int64_t ParseIndexField(const std::string& field, const std::string& where) {
  const auto value = ParseInt(field);
  if (!value || *value < 0) {
    throw Error(where + ": expected a non-negative integer index, got \"" + field + "\"");
  }
  return *value;
}

std::string IndexRangeOf(int64_t size) {
  return size > 0 ? "0.." + std::to_string(size - 1) : "none";
}

void CheckQueryInRange(int64_t query, int64_t num_queries, const std::string& where) {
  if (query < 0 || query >= num_queries) {
    throw Error(where + ": query index " + std::to_string(query) +
                " is out of range (the query folder has " + std::to_string(num_queries) +
                " images, indices " + IndexRangeOf(num_queries) + ")");
  }
}

void CheckReferenceInRange(int64_t reference, int64_t num_references, const std::string& where) {
  if (reference < 0 || reference >= num_references) {
    throw Error(where + ": reference index " + std::to_string(reference) +
                " is out of range (the reference folder has " + std::to_string(num_references) +
                " images, indices " + IndexRangeOf(num_references) + ")");
  }
}

// The hard negative of method.md §4: d + offset, or d - offset when that is past the end.
int64_t HardNegative(int64_t query, int64_t reference, int64_t offset, int64_t num_references) {
  if (offset < num_references - reference) return reference + offset;
  if (reference >= offset) return reference - offset;
  throw Error("folders too short for the calibration sets: the reference folder has " +
              std::to_string(num_references) + " images, so neither " + std::to_string(reference) +
              " + " + std::to_string(offset) + " nor " + std::to_string(reference) + " - " +
              std::to_string(offset) + " exists as the hard negative of query " +
              std::to_string(query) + " (reference " + std::to_string(reference) +
              "); choose a smaller CalibrationSetOptions::hard_offset");
}

// The sorted random-negative candidates for reference d: frames of `pool` (sorted) more than
// `offset` away from d and different from the hard negative.
std::vector<int64_t> Candidates(const std::vector<int64_t>& pool, int64_t reference, int64_t offset,
                                int64_t hard_negative) {
  std::vector<int64_t> candidates;
  for (int64_t k : pool) {
    const int64_t distance = k > reference ? k - reference : reference - k;
    if (distance > offset && k != hard_negative) candidates.push_back(k);
  }
  return candidates;
}

void CheckOptions(const CalibrationSetOptions& options, int64_t num_queries,
                  int64_t num_references) {
  if (num_queries <= 0) throw Error("the query folder has no images");
  if (num_references <= 0) throw Error("the reference folder has no images");
  if (options.queries.empty())
    throw Error("CalibrationSetOptions::queries is empty: no calibration query given");
  if (options.hard_offset < 1) {
    throw Error("CalibrationSetOptions::hard_offset must be a positive number of frames, got " +
                std::to_string(options.hard_offset));
  }
  if (options.gt_tolerance && options.hard_offset <= *options.gt_tolerance) {
    throw Error("CalibrationSetOptions::hard_offset " + std::to_string(options.hard_offset) +
                " must be larger than CalibrationSetOptions::gt_tolerance " +
                std::to_string(*options.gt_tolerance) +
                " (the hard negative must not be a true match)");
  }
  if (options.random_negatives < 0) {
    throw Error("CalibrationSetOptions::random_negatives must be >= 0, got " +
                std::to_string(options.random_negatives));
  }
  if (options.negative_range && options.negative_range->end >= num_references) {
    throw Error("CalibrationSetOptions::negative_range reaches frame " +
                std::to_string(options.negative_range->end) + " but the reference folder has " +
                std::to_string(num_references) + " images (indices " +
                IndexRangeOf(num_references) + ")");
  }
}

}  // namespace

uint64_t UniformIndex(std::mt19937_64& rng, uint64_t n) {
  if (n == 0) throw Error("internal: UniformIndex over an empty range");
  // 2^64 mod n, computed without 128-bit arithmetic: (2^64 - 1) mod n is one less, modulo n.
  const uint64_t remainder = (std::numeric_limits<uint64_t>::max() % n + 1) % n;
  // Accept x < 2^64 - remainder = floor(2^64 / n) * n, a whole number of copies of [0, n).
  const uint64_t first_rejected = 0 - remainder;  // 2^64 - remainder, mod 2^64
  for (;;) {
    const uint64_t x = rng();
    if (remainder == 0 || x < first_rejected) return x % n;
  }
}

std::vector<int64_t> SampleWithoutReplacement(std::vector<int64_t> candidates, int64_t count,
                                              std::mt19937_64& rng) {
  const auto size = static_cast<int64_t>(candidates.size());
  if (count < 0 || count > size) {
    throw Error("internal: cannot draw " + std::to_string(count) + " of " + std::to_string(size));
  }
  std::vector<int64_t> drawn;
  for (int64_t t = 0; t < count; ++t) {
    const auto j = t + static_cast<int64_t>(UniformIndex(rng, static_cast<uint64_t>(size - t)));
    std::swap(candidates[t], candidates[j]);
    drawn.push_back(candidates[t]);
  }
  return drawn;
}

std::vector<CalibrationSet> BuildCalibrationSets(const CalibrationSetOptions& options,
                                                 int64_t num_queries, int64_t num_references) {
  CheckOptions(options, num_queries, num_references);
  std::vector<int64_t> pool;
  if (options.negative_range) {
    pool = Expand(*options.negative_range);
  } else {
    for (int64_t k = 0; k < num_references; ++k) pool.push_back(k);
  }

  std::mt19937_64 rng(options.seed);
  std::vector<CalibrationSet> sets;
  for (int64_t query : options.queries) {
    CheckQueryInRange(query, num_queries, "CalibrationSetOptions::queries");
    CalibrationSet set;
    set.query = query;
    if (options.references) {
      const auto it = options.references->find(query);
      if (it == options.references->end()) {
        throw Error("CalibrationSetOptions::references: no reference given for calibration query " +
                    std::to_string(query));
      }
      set.reference = it->second;
      CheckReferenceInRange(
          set.reference, num_references,
          "CalibrationSetOptions::references (query " + std::to_string(query) + ")");
    } else {
      set.reference = query;
      if (query >= num_references) {
        throw Error("CalibrationSetOptions::queries: query index " + std::to_string(query) +
                    " has no frame-aligned reference (the reference folder has " +
                    std::to_string(num_references) +
                    " images); give the matching references in CalibrationSetOptions::references");
      }
    }
    const int64_t hard = HardNegative(query, set.reference, options.hard_offset, num_references);
    const std::vector<int64_t> candidates =
        Candidates(pool, set.reference, options.hard_offset, hard);
    if (static_cast<int64_t>(candidates.size()) < options.random_negatives) {
      throw Error("too few candidates for the random negatives of query " + std::to_string(query) +
                  " (reference " + std::to_string(set.reference) + "): " +
                  std::to_string(candidates.size()) + " frames of the negative range are more " +
                  "than CalibrationSetOptions::hard_offset " + std::to_string(options.hard_offset) +
                  " away, CalibrationSetOptions::random_negatives asks for " +
                  std::to_string(options.random_negatives) +
                  "; widen CalibrationSetOptions::negative_range or lower "
                  "CalibrationSetOptions::random_negatives / CalibrationSetOptions::hard_offset");
    }
    set.negatives.push_back(hard);
    for (int64_t k : SampleWithoutReplacement(candidates, options.random_negatives, rng)) {
      set.negatives.push_back(k);
    }
    sets.push_back(std::move(set));
  }
  return sets;
}

std::map<int64_t, int64_t> ReadPairsCsv(const std::string& path) {
  const auto rows = ReadCsvRows(path, "pairs file");
  const std::string where = "pairs file " + path;
  if (rows.empty()) throw Error(where + " is empty (expected the header query,reference)");
  const auto& header = rows.front().second;
  if (header.size() != 2 || header[0] != "query" || header[1] != "reference") {
    throw Error(where + " line " + std::to_string(rows.front().first) +
                ": expected the header \"query,reference\"");
  }
  std::map<int64_t, int64_t> pairs;
  for (size_t r = 1; r < rows.size(); ++r) {
    const auto& [line, fields] = rows[r];
    const std::string at = where + " line " + std::to_string(line);
    if (fields.size() != 2) {
      throw Error(at + ": expected 2 fields (query,reference), found " +
                  std::to_string(fields.size()));
    }
    const int64_t query = ParseIndexField(fields[0], at);
    const int64_t reference = ParseIndexField(fields[1], at);
    const auto [it, inserted] = pairs.emplace(query, reference);
    if (!inserted && it->second != reference) {
      throw Error(at + ": query " + std::to_string(query) + " already has the reference " +
                  std::to_string(it->second) +
                  " (a calibration query needs exactly one reference)");
    }
  }
  if (pairs.empty()) throw Error(where + " has a header but no pairs");
  return pairs;
}

std::vector<CalibrationSet> ReadSetsCsv(const std::string& path, int64_t num_queries,
                                        int64_t num_references,
                                        std::optional<int64_t> gt_tolerance) {
  const auto rows = ReadCsvRows(path, "sets file");
  const std::string where = "sets file " + path;
  if (rows.empty()) throw Error(where + " is empty (expected rows query,reference,neg1,...)");
  const size_t width = rows.front().second.size();
  std::vector<CalibrationSet> sets;
  for (const auto& [line, fields] : rows) {
    const std::string at = where + " line " + std::to_string(line);
    if (fields.size() < 3) {
      throw Error(at + ": expected query,reference and at least one negative, found " +
                  std::to_string(fields.size()) + " field(s)");
    }
    if (fields.size() != width) {
      throw Error(at + ": has " + std::to_string(fields.size()) + " fields, line " +
                  std::to_string(rows.front().first) + " has " + std::to_string(width) +
                  " (every set must have the same number of negatives)");
    }
    CalibrationSet set;
    set.query = ParseIndexField(fields[0], at);
    set.reference = ParseIndexField(fields[1], at);
    CheckQueryInRange(set.query, num_queries, at);
    CheckReferenceInRange(set.reference, num_references, at);
    std::set<int64_t> seen;
    for (size_t f = 2; f < fields.size(); ++f) {
      const int64_t negative = ParseIndexField(fields[f], at);
      CheckReferenceInRange(negative, num_references, at);
      if (negative == set.reference) {
        throw Error(at + ": negative " + std::to_string(negative) + " is the reference itself");
      }
      if (!seen.insert(negative).second) {
        throw Error(at + ": negative " + std::to_string(negative) + " is listed twice");
      }
      const int64_t distance =
          negative > set.reference ? negative - set.reference : set.reference - negative;
      if (gt_tolerance && distance <= *gt_tolerance) {
        throw Error(at + ": negative " + std::to_string(negative) +
                    " is within ReadSetsCsv(gt_tolerance) " + std::to_string(*gt_tolerance) +
                    " of the reference " + std::to_string(set.reference) +
                    " (it would be a true match)");
      }
      set.negatives.push_back(negative);
    }
    sets.push_back(std::move(set));
  }
  return sets;
}

}  // namespace vprfilter
