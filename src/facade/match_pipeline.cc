#include "vprfilter/facade/match_pipeline.h"

#include <filesystem>
#include <optional>

#include <fmt/format.h>

#include "matches_on_ranks.h"
#include "sequence/trajectory_search.h"
#include "vprfilter/core/atomic_file.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/evaluation/evaluation_outputs.h"
#include "vprfilter/evaluation/report.h"
#include "vprfilter/parallel/distribute.h"
#include "vprfilter/preprocessing/image_folder.h"

namespace vprfilter {
namespace {

// Without top_only the full matrix is an output (distances.npy) and must be held; above this
// many distances (1 GiB of float32) we point out that top_only would not need it.
constexpr int64_t kLargeMatrix = int64_t{1} << 28;

// The zero-norm warning and the evaluation of matches computed by any path.
EvaluatedMatches EvaluateMatches(TopMatchResult matches, const GroundTruth* truth,
                                 const WarningCallback& warning) {
  EvaluatedMatches result;
  result.matches = std::move(matches);
  if (result.matches.zero_norm_count > 0) {
    Warn(warning, fmt::format("{} zero-norm descriptors (distance 1 to everything)",
                              result.matches.zero_norm_count));
  }
  if (truth != nullptr) result.evaluation = Evaluate(result.matches.matches, *truth);
  return result;
}

}  // namespace

void MatchPipelineOptions::Check() const {
  if (reference_dir.empty()) throw Error("MatchPipelineOptions::reference_dir is required");
  if (query_dir.empty()) throw Error("MatchPipelineOptions::query_dir is required");
  if (out_dir.empty()) throw Error("MatchPipelineOptions::out_dir is required");
  if (k < 1) throw Error("MatchPipelineOptions::k must be >= 1, got " + std::to_string(k));
  if (window && *window < 0) {
    throw Error("MatchPipelineOptions::window must be >= 0, got " + std::to_string(*window));
  }
  if (report && ground_truth.kind == GroundTruthKind::kNone) {
    throw Error("MatchPipelineOptions::report needs a ground truth");
  }
  if (!queries.empty()) ParseIndexRange(queries, "MatchPipelineOptions::queries");
  if (sequence) {
    sequence->Check();
    if (top_only) {
      throw Error(
          "MatchPipelineOptions::sequence needs the full distance matrix: "
          "MatchPipelineOptions::top_only must be off");
    }
    if (!queries.empty() && ParseIndexRange(queries, "MatchPipelineOptions::queries").step != 1) {
      throw Error(
          "MatchPipelineOptions::sequence needs consecutive query frames: "
          "MatchPipelineOptions::queries " +
          queries + " has a step");
    }
  }
  index_search.Check();
  if (!index.factory.empty()) {
    index.Check();
    if (!top_only) {
      throw Error(
          "MatchPipelineOptions::index gives candidates, not distances.npy's full matrix: "
          "MatchPipelineOptions::top_only must be on");
    }
    if (descriptor != DescriptorKind::kCnn) {
      throw Error(
          "MatchPipelineOptions::index searches by cosine distance: seqslam-pixels "
          "descriptors (SAD) are matched exactly");
    }
  }
  ground_truth.Check();
  if (descriptor == DescriptorKind::kCnn) {
    describer.Check();
    return;
  }
  pixels.Check();
  const char* given = !describer.model.model.empty() ? "DescriberOptions::model.model"
                      : !describer.layer.empty()     ? "DescriberOptions::layer"
                      : !describer.filter_path.empty() || describer.filter
                          ? "DescriberOptions::filter_path"
                          : nullptr;
  if (given != nullptr) {
    throw Error(
        fmt::format("MatchPipelineOptions::descriptor {} uses no model, layer or filter, "
                    "but {} is given",
                    ToString(descriptor), given));
  }
}

EvaluatedMatches MatchAndEvaluate(const PlaceDatabase& database, const Tensor& queries,
                                  const TopMatchOptions& options, const GroundTruth* truth,
                                  const WarningCallback& warning,
                                  const IndexSearchOptions& search) {
  return EvaluateMatches(database.Match(queries, options, search), truth, warning);
}

MatchPipelineResult RunMatchPipeline(const MatchPipelineOptions& o) {
  o.Check();
  MatchPipelineResult result;
  // Everything that can fail cheaply fails before the network runs: folders, ground truth shape,
  // query subset, layer, filter.
  result.reference_images = ListImages(o.reference_dir);
  const std::vector<std::string> all_queries = ListImages(o.query_dir);
  result.query_indices = SelectQueryIndices(o.queries, static_cast<int64_t>(all_queries.size()),
                                            "MatchPipelineOptions::queries");
  for (const int64_t i : result.query_indices) result.query_images.push_back(all_queries[i]);
  const int64_t num_references = static_cast<int64_t>(result.reference_images.size());
  if (o.sequence) {
    internal::CheckShape(static_cast<int64_t>(result.query_indices.size()), num_references,
                         *o.sequence, false);
  }
  std::optional<GroundTruth> truth;
  if (o.ground_truth.kind != GroundTruthKind::kNone) {
    truth = LoadEvaluatedGroundTruth(o.ground_truth, num_references,
                                     static_cast<int64_t>(all_queries.size()), result.query_indices,
                                     o.warning);
  }
  const bool pixels = o.descriptor == DescriptorKind::kSeqSlamPixels;
  std::optional<Describer> describer;
  if (!pixels) describer.emplace(o.describer);
  if (std::filesystem::exists(o.out_dir) && !std::filesystem::is_directory(o.out_dir)) {
    throw Error("MatchPipelineOptions::out_dir " + o.out_dir + ": exists and is not a directory");
  }

  Communicator& comm = CommunicatorOrSingle(o.communicator);
  // Over the ranks in whole batches, gathered in order on rank 0 (one process: all here).
  const size_t unit = pixels ? 1 : static_cast<size_t>(describer->options().batch_size);
  const auto describe_rows = [&](const std::vector<std::string>& images, const ItemBlock& b,
                                 const std::string& stage) {
    const auto progress = [&](size_t done) {
      if (o.progress) o.progress(stage, done, b.size());
    };
    const std::vector<std::string> mine(images.begin() + b.begin, images.begin() + b.end);
    if (pixels) return DescribePixelFiles(mine, o.pixels, progress, o.describer.num_threads);
    return describer->DescribeFiles(mine, progress);
  };
  // Top-only over several ranks: every rank gets every reference and matches the queries it
  // described, so the matching is spread too (docs/scaling.md); otherwise rank 0 matches all.
  const bool match_on_ranks = comm.size() > 1 && o.top_only;
  const auto describe = [&](const std::vector<std::string>& images, const std::string& stage,
                            bool everywhere) {
    return RowsOnRanks(
        o.communicator, images.size(), unit,
        [&](const ItemBlock& b) { return describe_rows(images, b, stage); }, everywhere);
  };
  // Not saved, so it needs no identity (which would hash the model files).
  PlaceDatabase database(pixels ? PixelDescriptorLength(o.pixels) : describer->dim());
  const Tensor references =
      describe(result.reference_images, "describe references", match_on_ranks);
  Tensor queries;  // all queries on rank 0, or this rank's block when matching on ranks
  if (match_on_ranks) {
    const ItemBlock mine = BlockOfRank(result.query_images.size(), unit, comm.rank(), comm.size());
    if (mine.size() > 0) queries = describe_rows(result.query_images, mine, "describe queries");
  } else {
    queries = describe(result.query_images, "describe queries", false);
    if (comm.rank() != 0) return result;
  }
  database.Add(references, result.reference_images);
  if (!o.index.factory.empty() && comm.rank() == 0) database.BuildIndex(o.index);
  if (match_on_ranks) internal::ShareIndex(comm, database);
  const int64_t num_queries = static_cast<int64_t>(result.query_images.size());

  TopMatchOptions match;
  // Recall@20 needs 20 nearest references whatever `k` asks to list.
  match.k = std::max(o.k, kMaxRecallN);
  match.window = o.window ? *o.window : DefaultQualityWindow(o.ground_truth);
  match.keep_distances = !o.top_only;
  match.distance = DistanceFor(o.descriptor);
  if (!o.top_only && num_queries * database.size() > kLargeMatrix) {
    Warn(o.warning, fmt::format("keeping the {} x {} distance matrix for distances.npy; top-only "
                                "matching would hold one block of {} references at a time",
                                num_queries, database.size(), match.block_size));
  }
  TopMatchResult matches = match_on_ranks ? internal::MatchOnRanks(comm, database, queries,
                                                                   static_cast<size_t>(num_queries),
                                                                   match, o.index_search)
                                          : database.Match(queries, match, o.index_search);
  if (comm.rank() != 0) return result;
  EvaluatedMatches evaluated =
      EvaluateMatches(std::move(matches), truth ? &*truth : nullptr, o.warning);
  result.matches = std::move(evaluated.matches);
  result.evaluation = std::move(evaluated.evaluation);

  // Created only now, so a run that fails earlier leaves no output folder behind.
  PrepareOutputDir(o.out_dir, "MatchPipelineOptions::out_dir");
  const std::filesystem::path dir(o.out_dir);
  if (!o.top_only) WriteNpy((dir / "distances.npy").string(), result.matches.distances);
  WriteMatchesCsv((dir / "matches.csv").string(), result.matches.matches, result.query_indices,
                  truth ? &*truth : nullptr, o.k);
  nlohmann::json protocol =
      EvaluationProtocol(o.ground_truth.ToJson(), match.window, o.queries, result.query_indices);
  protocol["descriptor"] = ToString(o.descriptor);
  protocol["distance"] = ToString(match.distance);
  protocol["index"] = database.index() ? database.index()->info() : nlohmann::json(nullptr);
  protocol["sources"] = {{"reference", o.reference_dir}, {"query", o.query_dir}};
  if (pixels) {
    protocol["pixels"] = {{"width", o.pixels.width},
                          {"height", o.pixels.height},
                          {"patch_size", o.pixels.patch_size}};
  } else {
    protocol["sources"]["layer"] = o.describer.layer;
    protocol["sources"]["model"] = describer->model_name();
    protocol["sources"]["model_files"] = describer->model_files();
  }
  protocol["filter"] = o.describer.filter_path.empty() ? nlohmann::json(nullptr)
                                                       : nlohmann::json(o.describer.filter_path);
  if (truth) {
    result.summary = SummaryJson(*result.evaluation, protocol, result.query_indices);
    WriteEvaluationFiles(o.out_dir, result.summary, *result.evaluation);
    if (o.report) {
      ReportInputs inputs;
      inputs.title = "vprfilter match: " + o.query_dir + " against " + o.reference_dir +
                     (pixels ? " with " + o.pixels.Describe() : " at " + o.describer.layer);
      inputs.summary = result.summary;
      inputs.metrics = &*result.evaluation;
      inputs.distances = o.top_only ? nullptr : &result.matches.distances;
      inputs.matches = &result.matches.matches;
      inputs.truth = &*truth;
      inputs.query_images = result.query_images;
      inputs.reference_images = result.reference_images;
      WriteReport((dir / "report").string(), inputs);
    }
  } else {
    result.summary = {
        {"num_references", database.size()}, {"num_queries", num_queries}, {"protocol", protocol}};
    WriteFileAtomically((dir / "summary.json").string(), result.summary.dump(2) + "\n");
  }
  if (o.sequence) {
    // Every described query is searched and evaluated when it has a sequence match; its rows
    // are the consecutive frames query_indices.
    SequenceOptions sequence = *o.sequence;
    if (sequence.num_threads == 0) sequence.num_threads = o.describer.num_threads;
    std::vector<int64_t> rows(result.query_indices.size());
    for (size_t i = 0; i < rows.size(); ++i) rows[i] = static_cast<int64_t>(i);
    result.sequence = EvaluateSequences(
        result.matches.distances, sequence, rows, result.query_indices,
        static_cast<int64_t>(all_queries.size()), o.ground_truth, protocol, o.k, o.warning);
    WriteSequenceEvaluation((dir / "sequence").string(), *result.sequence, o.k);
  }
  return result;
}

}  // namespace vprfilter
