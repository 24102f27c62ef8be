#include "ground_truth_options.h"

#include "option_binding.h"

#include <tuple>

#include "vprfilter/core/error.h"
#include "vprfilter/core/index_range.h"
#include "vprfilter/facade/match_pipeline.h"

namespace vprfilter::cli {
namespace {

// FILE.mat[:VAR]: the variable defaults to the authors' name. A ':' before the extension belongs
// to the path, so only a suffix after ".mat:" is taken as the variable.
std::pair<std::string, std::string> SplitMatSpec(const std::string& spec) {
  const size_t pos = spec.rfind(".mat:");
  if (pos == std::string::npos) return {spec, "GPSMatrix"};
  const std::string variable = spec.substr(pos + 5);
  if (variable.empty()) throw Error("--gt-matrix " + spec + ": empty variable name after ':'");
  return {spec.substr(0, pos + 4), variable};
}

int SourceCount(const GroundTruthFlags& f) {
  return (f.tolerance_option->count() > 0) + !f.matrix.empty() + !f.npy.empty() + !f.csv.empty() +
         !f.gps.empty();
}

}  // namespace

bool GroundTruthFlags::HasGroundTruth() const { return SourceCount(*this) > 0; }

void GroundTruthFlags::Validate() const {
  if (SourceCount(*this) > 1) {
    throw Error(
        "give one ground truth source: --gt-tolerance, --gt-matrix, --gt-npy, --gt-csv or "
        "--gt-gps");
  }
  if (!gps.empty() && radius_option->count() == 0) {
    throw Error("--gt-gps needs --radius M (metres)");
  }
  if (gps.empty() && radius_option->count() > 0) throw Error("--radius needs --gt-gps");
  if (!queries.empty()) ParseIndexRange(queries, "--queries");
}

int64_t GroundTruthFlags::Window() const {
  if (window_option->count() > 0) return window;
  if (tolerance_option->count() > 0) return tolerance;
  return 10;
}

std::vector<int64_t> GroundTruthFlags::QueryIndices(int64_t num_queries) const {
  return SelectQueryIndices(queries, num_queries, "--queries");
}

GroundTruthSource GroundTruthFlags::ToSource() const {
  Validate();
  GroundTruthSource source;
  if (tolerance_option->count() > 0) {
    source.kind = GroundTruthKind::kFrameTolerance;
    source.tolerance = tolerance;
  } else if (!matrix.empty()) {
    source.kind = GroundTruthKind::kMat;
    std::tie(source.file, source.mat_variable) = SplitMatSpec(matrix);
  } else if (!npy.empty()) {
    source.kind = GroundTruthKind::kNpy;
    source.file = npy;
  } else if (!csv.empty()) {
    source.kind = GroundTruthKind::kCsv;
    source.file = csv;
  } else if (!gps.empty()) {
    source.kind = GroundTruthKind::kGps;
    source.reference_csv = gps.at(0);
    source.query_csv = gps.at(1);
    source.radius_m = radius;
  }
  return source;
}

std::optional<GroundTruth> GroundTruthFlags::Load(int64_t num_references, int64_t num_queries,
                                                  const std::vector<int64_t>& query_indices) const {
  const GroundTruthSource source = ToSource();
  if (source.kind == GroundTruthKind::kNone) return std::nullopt;
  return LoadEvaluatedGroundTruth(source, num_references, num_queries, query_indices, PrintWarning);
}

nlohmann::json GroundTruthFlags::ProtocolJson(const std::vector<int64_t>& query_indices) const {
  return {{"ground_truth", ToSource().ToJson()},
          {"window", Window()},
          {"queries", queries.empty() ? "all" : queries},
          {"query_indices", query_indices}};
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
                      "Quality exclusion window in reference frames (default: the frame "
                      "tolerance, else 10)")
          ->check(CLI::NonNegativeNumber);
  command.add_option("--queries", f.queries,
                     "Evaluate only queries S:T:E (0-based, END included; outputs keep this order "
                     "and name the original index)");
}

}  // namespace vprfilter::cli
