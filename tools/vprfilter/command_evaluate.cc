#include <optional>

#include <fmt/format.h>

#include "commands.h"
#include "ground_truth_options.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/descriptors/descriptor_store.h"
#include "vprfilter/evaluation/evaluation_outputs.h"
#include "vprfilter/evaluation/metrics.h"
#include "vprfilter/evaluation/place_matching.h"
#include "vprfilter/matching/top_matches.h"

namespace vprfilter::cli {
namespace {

struct EvaluateFlags {
  std::string distances, query_desc, reference_desc, out;
  std::string distance;  // empty: cosine
  GroundTruthFlags truth;
};

// Rows `indices` of a Q x R matrix, in that order.
Tensor SelectRows(const Tensor& matrix, const std::vector<int64_t>& indices) {
  const int64_t cols = matrix.dim(1);
  Tensor rows({static_cast<int64_t>(indices.size()), cols});
  for (size_t i = 0; i < indices.size(); ++i) {
    std::copy_n(matrix.data() + indices[i] * cols, cols, rows.data() + i * cols);
  }
  return rows;
}

// A descriptor file: a .npy read whole, or a descriptor store manifest (.json) whose shards stay
// memory-mapped and are matched in place.
struct Descriptors {
  std::optional<DescriptorStore> store;
  Tensor matrix;  // the .npy
  Shape shape;

  Descriptors(const std::string& path, const std::string& flag) {
    if (IsDescriptorManifest(path)) {
      store = DescriptorStore::Open(path);
      shape = {store->rows(), store->dim()};
    } else {
      matrix = ReadNpy(path);
      shape = matrix.shape();
    }
    if (shape.size() != 2) {
      throw Error(flag + " " + path + ": expected N x D descriptors, got " + ShapeToString(shape));
    }
  }
  Tensor Rows(const std::vector<int64_t>& indices) const {
    return store ? store->ReadRows(indices) : SelectRows(matrix, indices);
  }
  ReferenceRows AsReferences() const {
    if (!store) return ReferenceRows(matrix);
    ReferenceRows rows(store->dim());
    for (const DescriptorShard& shard : store->shards()) rows.Append(shard.data, shard.rows);
    return rows;
  }
};

void RunEvaluate(const EvaluateFlags& f) {
  const bool from_distances = !f.distances.empty();
  if (from_distances == (!f.query_desc.empty() || !f.reference_desc.empty())) {
    throw Error("give either --distances FILE.npy or both --query-desc and --reference-desc");
  }
  if (!from_distances && (f.query_desc.empty() || f.reference_desc.empty())) {
    throw Error("--query-desc and --reference-desc go together");
  }
  if (!f.truth.HasGroundTruth()) {
    throw Error(
        "evaluate needs a ground truth: --gt-tolerance, --gt-matrix, --gt-npy, --gt-csv "
        "or --gt-gps");
  }
  f.truth.Validate();
  const int64_t window = f.truth.Window();
  if (from_distances && !f.distance.empty()) {
    throw Error("--distance applies to --query-desc and --reference-desc, not to --distances");
  }
  const DistanceKind distance =
      f.distance.empty() ? TopMatchOptions{}.distance : DistanceKindFromString(f.distance);

  // Recall@20 needs the 20 nearest references of each query.
  constexpr int64_t kTop = 20;
  std::vector<int64_t> indices;
  std::optional<GroundTruth> truth;
  std::vector<QueryMatch> matches;
  nlohmann::json sources;
  if (from_distances) {
    const Tensor all = ReadNpy(f.distances);
    if (all.rank() != 2) {
      throw Error("--distances " + f.distances + ": expected a queries x references matrix, got " +
                  ShapeToString(all.shape()));
    }
    indices = f.truth.QueryIndices(all.dim(0));
    truth = f.truth.Load(all.dim(1), all.dim(0), indices);
    matches = MatchPlaces(SelectRows(all, indices), window, kTop);
    sources = {{"distances", f.distances}};
  } else {
    const Descriptors queries(f.query_desc, "--query-desc");
    const Descriptors references(f.reference_desc, "--reference-desc");
    if (queries.shape[1] != references.shape[1]) {
      throw Error("--query-desc " + f.query_desc + " (" + ShapeToString(queries.shape) +
                  ") and --reference-desc " + f.reference_desc + " (" +
                  ShapeToString(references.shape) + ") must be N x D with the same D");
    }
    if (queries.store && references.store) {
      const std::string difference = SourceDifference(*queries.store, *references.store);
      if (!difference.empty()) {
        throw Error("--query-desc " + f.query_desc + " and --reference-desc " + f.reference_desc +
                    " hold descriptors made differently: " + difference);
      }
    }
    indices = f.truth.QueryIndices(queries.shape[0]);
    truth = f.truth.Load(references.shape[0], queries.shape[0], indices);
    TopMatchOptions options;
    options.top_n = kTop;
    options.window = window;
    options.distance = distance;
    // Blocked, so evaluating against 100,000 references never holds the full matrix.
    // A store is matched shard by shard in place: identical to its concatenated matrix.
    TopMatchResult result =
        BlockedTopMatches(queries.Rows(indices), references.AsReferences(), options);
    if (result.zero_norm_count > 0) {
      fmt::print(stderr, "warning: {} zero-norm descriptors (distance 1 to everything)\n",
                 result.zero_norm_count);
    }
    matches = std::move(result.matches);
    sources = {{"query_descriptors", f.query_desc}, {"reference_descriptors", f.reference_desc}};
  }
  // A distance matrix is evaluated as given: its distance is whatever produced it.
  const std::string distance_name = from_distances ? "given" : ToString(distance);
  const EvaluationReport report = Evaluate(matches, *truth);
  nlohmann::json protocol = f.truth.ProtocolJson(indices);
  protocol["sources"] = sources;
  protocol["distance"] = distance_name;
  protocol["filter"] = nullptr;  // descriptors are evaluated as given
  fmt::print("{}", FormatMetrics(report));
  if (!f.out.empty()) {
    PrepareOutputDir(f.out, "--out");
    WriteEvaluationFiles(f.out, SummaryJson(report, protocol, indices), report);
  }
}

}  // namespace

void RegisterEvaluate(CLI::App& app) {
  auto* command = app.add_subcommand("evaluate",
                                     "Paper PR (quality), Recall@1/5/10/20 and standard PR "
                                     "(docs/method.md §7) from a distance matrix or "
                                     "two descriptor files");
  auto f = std::make_shared<EvaluateFlags>();
  command->add_option("--distances", f->distances,
                      "Distance matrix .npy, queries x references (as `match` writes it)");
  command->add_option("--query-desc", f->query_desc,
                      "Query descriptors .npy (Q x D) or descriptor store manifest .json");
  command->add_option("--reference-desc", f->reference_desc,
                      "Reference descriptors .npy (R x D) or descriptor store manifest .json "
                      "(matched from its memory-mapped shards)");
  command
      ->add_option("--distance", f->distance,
                   "Distance of the descriptor files: cosine (CNN descriptors) or sad "
                   "(seqslam-pixels; docs/seqslam_pixels.md)")
      ->check(CLI::IsMember({ToString(DistanceKind::kCosine), ToString(DistanceKind::kSad)}))
      ->default_str(ToString(TopMatchOptions{}.distance));
  AddGroundTruthFlags(*command, f->truth);
  command->add_option("--out", f->out,
                      "Output folder: summary.json, pr_paper.csv, pr_standard.csv (default: "
                      "print only)");
  command->callback([f]() { RunEvaluate(*f); });
}

}  // namespace vprfilter::cli
