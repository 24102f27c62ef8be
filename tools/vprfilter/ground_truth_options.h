#pragma once

// The ground-truth flags shared by `match`, `evaluate` and `sequence` (method.md §8), plus --window
// and --queries, which only make sense together with them. They are translated into the library's
// GroundTruthSpec, which chooses and checks the source.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "vprfilter/evaluation/ground_truth_source.h"

namespace vprfilter::cli {

struct GroundTruthFlags {
  int64_t tolerance = 0;
  std::string matrix;  // FILE.mat[:VAR]
  std::string npy, csv;
  std::vector<std::string> gps;  // REF.csv QUERY.csv
  double radius = 0;
  int64_t window = 0;
  std::string queries;  // S:T:E
  CLI::Option *tolerance_option = nullptr, *radius_option = nullptr, *window_option = nullptr;

  // The flags given, as the library takes them.
  GroundTruthSpec ToSpec() const;
  // ToSpec().ToSource(): kind kNone when no source was given; Error for conflicting flags.
  GroundTruthSource ToSource() const;
  // --window when given (else the library's default for the source).
  std::optional<int64_t> Window() const;
};

void AddGroundTruthFlags(CLI::App& command, GroundTruthFlags& flags);

}  // namespace vprfilter::cli
