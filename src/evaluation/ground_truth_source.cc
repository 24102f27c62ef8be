#include "vprfilter/evaluation/ground_truth_source.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

struct KindName {
  GroundTruthKind kind;
  const char* name;
};
constexpr KindName kKindNames[] = {
    {GroundTruthKind::kNone, "none"}, {GroundTruthKind::kFrameTolerance, "frame_tolerance"},
    {GroundTruthKind::kMat, "mat"},   {GroundTruthKind::kNpy, "npy"},
    {GroundTruthKind::kCsv, "csv"},   {GroundTruthKind::kGps, "gps"}};

}  // namespace

const char* GroundTruthKindName(GroundTruthKind kind) {
  for (const KindName& k : kKindNames) {
    if (k.kind == kind) return k.name;
  }
  return "none";
}

GroundTruthKind GroundTruthKindFromString(const std::string& name) {
  for (const KindName& k : kKindNames) {
    if (name == k.name) return k.kind;
  }
  throw Error("ground-truth kind '" + name +
              "': expected none, frame_tolerance, mat, npy, csv or gps");
}

void GroundTruthSource::Check() const {
  switch (kind) {
    case GroundTruthKind::kNone:
      return;
    case GroundTruthKind::kFrameTolerance:
      if (tolerance < 0) {
        throw Error("GroundTruthSource::tolerance must be >= 0, got " + std::to_string(tolerance));
      }
      return;
    case GroundTruthKind::kMat:
      if (mat_variable.empty()) throw Error("GroundTruthSource::mat_variable must not be empty");
      [[fallthrough]];
    case GroundTruthKind::kNpy:
    case GroundTruthKind::kCsv:
      if (file.empty()) {
        throw Error(std::string("GroundTruthSource::file is required for a ") +
                    GroundTruthKindName(kind) + " ground truth");
      }
      return;
    case GroundTruthKind::kGps:
      if (reference_csv.empty() || query_csv.empty()) {
        throw Error("GroundTruthSource::reference_csv and query_csv are required for GPS");
      }
      if (!(radius_m >= 0)) throw Error("GroundTruthSource::radius_m must be >= 0 metres");
      return;
  }
}

GroundTruth GroundTruthSource::Load(int64_t num_references, int64_t num_queries,
                                    const std::string& compared) const {
  Check();
  GroundTruth truth;
  switch (kind) {
    case GroundTruthKind::kNone:
      throw Error("GroundTruthSource::kind is none: there is no ground truth to load");
    case GroundTruthKind::kFrameTolerance:
      return GroundTruth::FromFrameTolerance(num_references, num_queries, tolerance);
    case GroundTruthKind::kMat:
      truth = ReadMatGroundTruth(file, mat_variable);
      truth.CheckShape(num_references, num_queries, "ground-truth matrix " + file, compared);
      return truth;
    case GroundTruthKind::kNpy:
      truth = ReadNpyGroundTruth(file);
      truth.CheckShape(num_references, num_queries, "ground-truth array " + file, compared);
      return truth;
    case GroundTruthKind::kCsv:
      return ReadCsvGroundTruth(file, num_references, num_queries);
    case GroundTruthKind::kGps:
      truth = GroundTruth::FromGps(reference_csv, query_csv, radius_m);
      truth.CheckShape(
          num_references, num_queries,
          "GPS ground truth " + reference_csv + " " + query_csv + " (rows of the CSV files)",
          compared);
      return truth;
  }
  return truth;
}

nlohmann::json GroundTruthSource::ToJson() const {
  switch (kind) {
    case GroundTruthKind::kNone:
      return nullptr;
    case GroundTruthKind::kFrameTolerance:
      return {{"source", "frame_tolerance"}, {"tolerance_frames", tolerance}};
    case GroundTruthKind::kMat:
      return {{"source", "mat"}, {"file", file}, {"variable", mat_variable}};
    case GroundTruthKind::kNpy:
    case GroundTruthKind::kCsv:
      return {{"source", GroundTruthKindName(kind)}, {"file", file}};
    case GroundTruthKind::kGps:
      return {{"source", "gps"},
              {"reference_csv", reference_csv},
              {"query_csv", query_csv},
              {"radius_m", radius_m}};
  }
  return nullptr;
}

GroundTruthSource MatGroundTruthSource(const std::string& spec, const std::string& what) {
  GroundTruthSource source;
  source.kind = GroundTruthKind::kMat;
  source.file = spec;
  const size_t pos = spec.rfind(".mat:");
  if (pos != std::string::npos) {
    source.file = spec.substr(0, pos + 4);
    source.mat_variable = spec.substr(pos + 5);
    if (source.mat_variable.empty()) {
      throw Error(what + " " + spec + ": empty variable name after ':' (expected FILE.mat:VAR)");
    }
  }
  return source;
}

GroundTruthSource GroundTruthSpec::ToSource() const {
  if (tolerance.has_value() + matrix.has_value() + npy.has_value() + csv.has_value() +
          gps.has_value() >
      1) {
    throw Error(
        "give one ground truth source: GroundTruthSpec::tolerance, GroundTruthSpec::matrix, "
        "GroundTruthSpec::npy, GroundTruthSpec::csv or GroundTruthSpec::gps");
  }
  if (gps && !radius_m) {
    throw Error("GroundTruthSpec::gps needs GroundTruthSpec::radius_m (metres)");
  }
  if (radius_m && !gps) throw Error("GroundTruthSpec::radius_m needs GroundTruthSpec::gps");
  GroundTruthSource source;
  if (tolerance) {
    source.kind = GroundTruthKind::kFrameTolerance;
    source.tolerance = *tolerance;
  } else if (matrix) {
    source = MatGroundTruthSource(*matrix, "GroundTruthSpec::matrix");
  } else if (npy || csv) {
    source.kind = npy ? GroundTruthKind::kNpy : GroundTruthKind::kCsv;
    source.file = npy ? *npy : *csv;
  } else if (gps) {
    source.kind = GroundTruthKind::kGps;
    source.reference_csv = gps->first;
    source.query_csv = gps->second;
    source.radius_m = *radius_m;
  }
  source.Check();
  return source;
}

GroundTruth SelectEvaluatedQueries(const GroundTruth& truth,
                                   const std::vector<int64_t>& query_indices,
                                   const WarningCallback& warning) {
  GroundTruth selected = truth.Select(query_indices);
  const std::vector<int64_t> without = selected.QueriesWithoutMatch();
  if (!without.empty()) {
    std::vector<int64_t> original;
    for (const int64_t i : without) original.push_back(query_indices[i]);
    Warn(warning, fmt::format("{} of {} queries have no true match (query {}): they stay in the "
                              "paper PR (as FP or FN) and are left out of the Recall@N "
                              "denominator",
                              original.size(), query_indices.size(), fmt::join(original, " ")));
  }
  return selected;
}

GroundTruth LoadEvaluatedGroundTruth(const GroundTruthSource& source, int64_t num_references,
                                     int64_t num_queries, const std::vector<int64_t>& query_indices,
                                     const WarningCallback& warning) {
  return SelectEvaluatedQueries(source.Load(num_references, num_queries), query_indices, warning);
}

int64_t DefaultQualityWindow(const GroundTruthSource& source) {
  return source.kind == GroundTruthKind::kFrameTolerance ? source.tolerance : kAuthorsQualityWindow;
}

RecordedGroundTruth RecordedGroundTruth::FromSource(const GroundTruthSource& source,
                                                    int64_t num_references, int64_t num_queries,
                                                    const std::string& compared) {
  RecordedGroundTruth g;
  g.truth = source.Load(num_references, num_queries, compared);
  g.record = source.ToJson();
  g.default_window = DefaultQualityWindow(source);
  g.what = std::string(GroundTruthKindName(source.kind)) + " ground truth";
  return g;
}

}  // namespace vprfilter
