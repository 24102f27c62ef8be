#include "ground_truth_options.h"

#include <initializer_list>
#include <utility>

#include <fmt/format.h>

#include "option_binding.h"

namespace vprfilter::cli {

GroundTruthSpec GroundTruthFlags::ToSpec() const {
  GroundTruthSpec spec;
  if (tolerance_option->count() > 0) spec.tolerance = tolerance;
  if (!matrix.empty()) spec.matrix = matrix;
  if (!npy.empty()) spec.npy = npy;
  if (!csv.empty()) spec.csv = csv;
  if (!gps.empty()) spec.gps = {gps.at(0), gps.at(1)};
  if (radius_option->count() > 0) spec.radius_m = radius;
  return spec;
}

GroundTruthSource GroundTruthFlags::ToSource() const { return ToSpec().ToSource(); }

std::optional<int64_t> GroundTruthFlags::Window() const {
  if (window_option->count() == 0) return std::nullopt;
  return window;
}

void AddGroundTruthFlags(CLI::App& command, GroundTruthFlags& f) {
  const std::string group = "Ground truth (docs/method.md §8; one source)";
  f.tolerance_option =
      command
          .add_option("--gt-tolerance", f.tolerance,
                      "Frame-aligned traverses: query q matches references within +-N frames")
          ->check(CLI::NonNegativeNumber)
          ->group(group);
  command
      .add_option("--gt-matrix", f.matrix,
                  "MATLAB .mat (v5/v7.3, sparse or dense), references x queries; FILE.mat:VAR "
                  "picks the variable (default GPSMatrix)")
      ->group(group);
  command.add_option("--gt-npy", f.npy, "Plain 2-D .npy, references x queries, nonzero = true")
      ->group(group);
  command
      .add_option("--gt-csv", f.csv,
                  "CSV with header query,reference (pairs) or query,first,last (ranges), 0-based")
      ->group(group);
  command
      .add_option("--gt-gps", f.gps,
                  "REF.csv QUERY.csv with header lat,lon (haversine) or easting,northing")
      ->expected(2)
      ->group(group);
  f.radius_option = command.add_option("--radius", f.radius, "Match radius in metres for --gt-gps")
                        ->check(CLI::NonNegativeNumber)
                        ->group(group);
  f.window_option =
      command
          .add_option("--window", f.window,
                      fmt::format("Quality exclusion window in reference frames (default: the "
                                  "frame tolerance, else {}, the authors' value)",
                                  kAuthorsQualityWindow))
          ->check(CLI::NonNegativeNumber);
  command.add_option("--queries", f.queries,
                     "Evaluate only queries S:T:E (0-based, END included; outputs keep this order "
                     "and name the original index)");
  for (const auto& [flag, field] : std::initializer_list<std::pair<const char*, const char*>>{
           {"--gt-tolerance", "GroundTruthSpec::tolerance"},
           {"--gt-matrix", "GroundTruthSpec::matrix"},
           {"--gt-npy", "GroundTruthSpec::npy"},
           {"--gt-csv", "GroundTruthSpec::csv"},
           {"--gt-gps", "GroundTruthSpec::gps"},
           {"--radius", "GroundTruthSpec::radius_m"},
           {"--window", "EvaluationOptions::window"},
           {"--queries", "EvaluationOptions::queries"}}) {
    BindFlag(command, flag, field);
  }
}

}  // namespace vprfilter::cli
