#pragma once

// The batch matching pipeline behind `vprfilter match`: describe a reference and a query folder,
// match every query (method.md §6), evaluate against a ground truth (method.md §7-8) and write
// the output files (docs/cli.md, "match"). The CLI, the experiment and Python use this one path.

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "vprfilter/calibration/calibration_set.h"
#include "vprfilter/core/callbacks.h"
#include "vprfilter/descriptors/pixel_descriptor.h"
#include "vprfilter/evaluation/ground_truth_source.h"
#include "vprfilter/evaluation/metrics.h"
#include "vprfilter/facade/describer.h"
#include "vprfilter/facade/place_database.h"
#include "vprfilter/facade/sequence_evaluation.h"
#include "vprfilter/matching/top_matches.h"
#include "vprfilter/parallel/communicator.h"

namespace vprfilter {

// Progress of one stage ("describe references", "describe queries"): `done` of `total` items.
using StageProgressCallback =
    std::function<void(const std::string& stage, size_t done, size_t total)>;

struct MatchPipelineOptions {
  // cnn: the describer's layer, compared by cosine distance; seqslam-pixels: SeqSLAM's
  // normalised pixels (`pixels`), compared by SAD, with no model, layer or filter.
  DescriptorKind descriptor = DescriptorKind::kCnn;
  DescriberOptions describer;      // cnn: model, layer, filter, batch size, threads, cache
  PixelDescriptorOptions pixels;   // seqslam-pixels: size and patch size
  std::string reference_dir;       // reference image folder (natural sort order; required)
  std::string query_dir;           // query image folder (natural sort order; required)
  std::string out_dir;             // output folder (required; created after every check passed)
  GroundTruthSource ground_truth;  // kNone: match only, no evaluation
  // Quality window in reference frames; default DefaultQualityWindow(ground_truth).
  std::optional<int64_t> window;
  // Evaluate only the queries "S:T:E" (0-based, END included; see ParseIndexRange); outputs
  // keep this order and name the original index. Empty: all.
  std::string queries;
  int64_t k = kDefaultK;  // nearest references listed per query in matches.csv
  bool top_only = false;  // blocked, constant memory; no distances.npy
  // Approximate search (docs/index.md): a FAISS index over the references (needs top_only and
  // CNN descriptors; empty factory: exact), searched with `index_search`.
  PlaceIndexOptions index;
  IndexSearchOptions index_search;
  bool report = false;  // also out_dir/report/ (needs a ground truth)
  // Also sequence matching (docs/sequence.md) on the distance matrix, evaluated beside the single
  // frames and written to out_dir/sequence/ (matches.csv, summary.json, PR files). Needs the full
  // matrix (top_only off) and consecutive query frames (queries empty or with step 1); its
  // num_threads 0 takes the describer's.
  std::optional<SequenceOptions> sequence;
  StageProgressCallback progress;  // in a parallel run: the images of the calling rank's share
  WarningCallback warning;         // e.g. queries without a true match, zero-norm descriptors
  // The ranks the reference and query images are described on (whole batches per rank, so the
  // descriptors are the one-process ones; docs/scaling.md); null: this process. With top_only
  // each rank also matches the queries it described (against every reference, through rank 0's
  // index if any); otherwise rank 0 matches. Rank 0 evaluates and writes; on the other ranks the
  // result holds only the image lists.
  Communicator* communicator = nullptr;

  // Error naming the field for missing folders, k < 1, a negative window, report without a
  // ground truth, a model, layer or filter given with seqslam-pixels, a sequence with
  // top_only or a query subset with a step, or an index without top_only or with seqslam-pixels.
  void Check() const;
};

struct MatchPipelineResult {
  std::vector<std::string> reference_images, query_images;  // query_images: the evaluated ones
  std::vector<int64_t> query_indices;                       // original index of each query
  TopMatchResult matches;
  std::optional<EvaluationReport> evaluation;  // with a ground truth
  nlohmann::json summary;                      // what summary.json holds
  std::optional<SequenceEvaluation> sequence;  // with MatchPipelineOptions::sequence
};

MatchPipelineResult RunMatchPipeline(const MatchPipelineOptions& options);

// The matching and evaluation step shared by the pipeline and the experiment grid: matches the
// queries against the database (keeping the full matrix when `keep_distances`) and, with a
// ground truth over exactly these queries, evaluates. Warns (through `warning`) about zero-norm
// descriptors.
struct EvaluatedMatches {
  TopMatchResult matches;
  std::optional<EvaluationReport> evaluation;
};
EvaluatedMatches MatchAndEvaluate(const PlaceDatabase& database, const Tensor& queries,
                                  const TopMatchOptions& options, const GroundTruth* truth,
                                  const WarningCallback& warning = {},
                                  const IndexSearchOptions& search = {});

}  // namespace vprfilter
