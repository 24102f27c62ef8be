#include "vprfilter/experiment/experiment.h"

#include <fmt/format.h>

#include <filesystem>
#include <optional>
#include <set>

#include "experiment_baselines.h"
#include "experiment_outputs.h"
#include "row_comparisons.h"
#include "sequence_rows.h"
#include "vprfilter/calibration/aggregation.h"
#include "vprfilter/calibration/calibration_run.h"
#include "vprfilter/calibration/calibration_set.h"
#include "vprfilter/calibration/random_filter.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/json_file.h"
#include "vprfilter/evaluation/metrics.h"
#include "vprfilter/evaluation/place_matching.h"
#include "vprfilter/evaluation/report.h"
#include "vprfilter/facade/match_pipeline.h"
#include "vprfilter/filtering/feature_map_filter.h"
#include "vprfilter/model/model_identity.h"
#include "vprfilter/parallel/distribute.h"
#include "vprfilter/preprocessing/image_folder.h"
#include "vprfilter/preprocessing/preprocessing.h"

namespace vprfilter {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

class ExperimentRunner {
 public:
  ExperimentRunner(const ExperimentConfig& c, const ExperimentOptions& o)
      : c_(c), o_(o), comm_(CommunicatorOrSingle(o.communicator)) {
    model_ = LoadModel(c.model, o.network);
    model_key_ = ModelIdentityKey(IdentifyModel(model_));
    queries_ = ListImages(c.query_dir);
    references_ = ListImages(c.reference_dir);
    test_set_ = SelectExperimentTestSet(c, queries_, references_);
    span_ = internal::TestSpan(test_set_.queries);
    for (int64_t q : test_set_.queries) test_images_.push_back(queries_[q]);
    for (int64_t r : test_set_.references) test_reference_images_.push_back(references_[r]);
    truth_ = GroundTruth::FromFrameTolerance(static_cast<int64_t>(references_.size()),
                                             static_cast<int64_t>(queries_.size()), c.gt_tolerance)
                 .Select(test_set_.queries)
                 .SelectReferences(test_set_.references);
    CalibrationSetOptions so;
    so.queries = c.calibration_queries;
    so.hard_offset = c.hard_offset;
    so.random_negatives = c.negatives;
    so.seed = c.seed;
    so.gt_tolerance = c.gt_tolerance;
    so.negative_range = c.negative_range;
    sets_ = BuildCalibrationSets(so, static_cast<int64_t>(queries_.size()),
                                 static_cast<int64_t>(references_.size()));
    // Before any calibration: a bad baseline fails now, not after the grid.
    baselines_.emplace(c, o, queries_.size(), references_.size());
    if (root()) fs::create_directories(fs::path(o.out_dir) / "filters");
  }

  // Rank 0 (or the only process): it matches, evaluates and writes.
  bool root() const { return comm_.rank() == 0; }

  // ExperimentOptions::should_stop, asked in one process only (ranks would not stop together).
  void StopIfAsked() const {
    if (comm_.size() == 1 && StopRequested(o_.should_stop)) {
      throw Stopped(
          "experiment stopped as ExperimentOptions::should_stop asked; run it again with the same "
          "config and ExperimentOptions::out_dir to continue");
    }
  }

  const ExperimentTestSet& test_set() const { return test_set_; }

  std::vector<ExperimentRow> Run() {
    std::vector<ExperimentRow> rows;
    for (const std::string& e : c_.extraction_layers) {
      Row(rows, e, ExperimentRowKind::kNone, FeatureMapFilter{}, 0);
      if (c_.same_layer && c_.method == CalibrationMethod::kSoft) {
        SoftRows(rows, e, e);
      } else if (c_.same_layer) {
        const std::string path = Calibrate(e, e, SetsFor(e, e));
        Row(rows, e, ExperimentRowKind::kSameLayer, ReadFeatureMapFilter(path), SetsFor(e, e));
      }
      for (const std::string& f : c_.filter_layers) {
        if (!model_.network->ComesBefore(f, e)) continue;
        if (c_.method == CalibrationMethod::kSoft) {
          SoftRows(rows, f, e);
          continue;
        }
        const size_t sets = SetsFor(f, e);
        const std::string path = Calibrate(f, e, sets);
        const FeatureMapFilter filter = ReadFeatureMapFilter(path);
        Row(rows, e, ExperimentRowKind::kEarly, filter, sets);
        if (c_.random_control) {
          const FeatureMapFilter random = MakeRandomFilter(filter, path, {c_.random_seed, {}});
          Row(rows, e, ExperimentRowKind::kRandom, random, sets);
        }
      }
      CalibrationCountSweep(e, rows);
    }
    for (size_t i = 0; i < c_.baselines.size(); ++i) BaselineRow(rows, i);
    return rows;
  }

 private:
  // The soft filter of F -> E, its permuted-weights control, its thresholded hard filter and
  // that one's random control.
  void SoftRows(std::vector<ExperimentRow>& rows, const std::string& f, const std::string& e) {
    const size_t sets = SetsFor(f, e);
    const std::string path = Calibrate(f, e, sets);
    const FeatureMapFilter soft = ReadFeatureMapFilter(path);
    Row(rows, e, ExperimentRowKind::kSoft, soft, sets);
    if (c_.random_control) {
      Row(rows, e, ExperimentRowKind::kSoftRandom,
          MakePermutedSoftFilter(soft, path, c_.random_seed), sets);
    }
    const FeatureMapFilter hard = HardFilterOfSoft(soft, path);
    Row(rows, e, ExperimentRowKind::kSoftHard, hard, sets);
    if (c_.random_control) {
      Row(rows, e, ExperimentRowKind::kRandom, MakeRandomFilter(hard, path, {c_.random_seed, {}}),
          sets);
    }
  }

  // The calibration-count sweep for E reuses the per-set selections of E's first early-layer
  // filter (E itself when none comes before it): the search on each set is independent of the
  // others, only the vote over the first n sets changes.
  // With a headline pair, only the headline is swept. (The config allows it only with aggregate
  // vote and cut own, where that holds.)
  void CalibrationCountSweep(const std::string& e, std::vector<ExperimentRow>& rows) {
    if (c_.calibration_counts.empty()) return;
    std::string f = e;
    if (!c_.headline_extraction_layer.empty()) {
      if (e != c_.headline_extraction_layer) return;
      f = c_.headline_filter_layer;
    } else {
      for (const std::string& candidate : c_.filter_layers) {
        if (model_.network->ComesBefore(candidate, e)) {
          f = candidate;
          break;
        }
      }
    }
    const std::string path = Calibrate(f, e, sets_.size());
    const std::vector<SetResult> all = SetResultsFromJson(ReadJsonObject(path, "filter"));
    const int64_t channels = ZeroableChannels(model_.network->OutputShape(f), f);
    for (int64_t n : c_.calibration_counts) {
      const std::vector<SetResult> first(all.begin(), all.begin() + n);
      FeatureMapFilter filter;
      filter.filter_layer = f;
      filter.removed_channels = ChannelsAboveVote(CountVotes(first, channels), n, c_.vote);
      Row(rows, e, ExperimentRowKind::kCalibrationCount, filter, n);
    }
  }

  // All sets for the headline pair (and for every pair without `grid_sets`), else the first
  // grid_sets: the sets are built in order from one generator, so the first n are exactly the
  // sets a run with the first n calibration queries builds.
  size_t SetsFor(const std::string& f, const std::string& e) const {
    const bool headline = f == c_.headline_filter_layer && e == c_.headline_extraction_layer;
    return headline || c_.grid_sets == 0 ? sets_.size() : static_cast<size_t>(c_.grid_sets);
  }

  json CalibrationOptions(const std::string& f, const std::string& e, size_t sets) const {
    const std::vector<int64_t> queries(c_.calibration_queries.begin(),
                                       c_.calibration_queries.begin() + sets);
    json options = {{"experiment", c_.name},
                    {"filter_layer", f},
                    {"extract_layer", e},
                    {"calibration_queries", queries},
                    {"hard_offset", c_.hard_offset},
                    {"negatives", c_.negatives},
                    {"seed", c_.seed},
                    {"batch_size", c_.batch_size},
                    {"cap", c_.cap},
                    {"vote", c_.vote},
                    {"gt_tolerance", c_.gt_tolerance},
                    {"preprocessing", model_.preprocessing.Describe()}};
    // Only when not the paper's, so that filters calibrated before the keys existed still match.
    RecordCalibrationModes(options, SearchFields(), c_.aggregate, c_.cut);
    RecordSoftFilterOptions(options, c_.method, c_.soft);
    // Only when set, so that filters calibrated before the key existed are still reused.
    if (c_.negative_range) {
      const IndexRange& n = *c_.negative_range;
      options["negative_range"] = fmt::format("{}:{}:{}", n.start, n.step, n.end);
    }
    return options;
  }

  // The config's search modes, as the calibrations use them.
  FilterSearchOptions SearchFields() const {
    FilterSearchOptions search;
    search.objective = c_.objective;
    search.search = c_.search;
    search.screen = c_.screen;
    return search;
  }

  // The filter file for F -> E from the first `sets` sets: reused when an earlier run wrote it
  // with the same options.
  std::string Calibrate(const std::string& f, const std::string& e, size_t sets) {
    const std::string path =
        (fs::path(o_.out_dir) / "filters" / (FileSafe(e) + "__" + FileSafe(f) + ".json")).string();
    json options = CalibrationOptions(f, e, sets);
    bool reuse = false;
    if (root() && fs::exists(path)) {
      json recorded = ReadJsonObject(path, "filter").value("options", json::object());
      recorded.erase("strategy");
      reuse = recorded == options;
    }
    // Rank 0 decides; afterwards every rank reads the file it wrote.
    if (comm_.size() > 1) reuse = comm_.Broadcast(reuse ? "1" : "0") == "1";
    if (reuse) return path;
    if (o_.calibration_started) o_.calibration_started({f, e, sets});
    CalibrationRunOptions run;
    run.search.filter_layer = f;
    run.search.extract_layer = e;
    run.search.batch_size = c_.batch_size;
    run.search.cap = c_.cap;
    run.sets.assign(sets_.begin(), sets_.begin() + static_cast<std::ptrdiff_t>(sets));
    run.query_images = queries_;
    run.reference_images = references_;
    run.search.objective = c_.objective;
    run.search.search = c_.search;
    run.search.screen = c_.screen;
    run.vote_threshold = c_.vote;
    run.aggregate = c_.aggregate;
    run.cut = c_.cut;
    run.method = c_.method;
    run.soft = c_.soft;
    run.seed = c_.seed;
    run.options = options;
    run.checkpoint_path = CheckpointPathFor(path);
    run.resume = true;
    run.progress = o_.calibration_progress;
    if (comm_.size() == 1) run.should_stop = o_.should_stop;
    run.communicator = o_.communicator;
    const CalibrationRunResult result = RunCalibration(model_, run);
    if (root()) {
      WriteCalibratedFilter(path, result.record);
      fs::remove(run.checkpoint_path);
    }
    comm_.Barrier();  // the filter file is written before any rank reads it
    return path;
  }

  // Appends the row, then its sequence twins.
  void Row(std::vector<ExperimentRow>& rows, const std::string& e, ExperimentRowKind kind,
           const FeatureMapFilter& filter, size_t sets) {
    StopIfAsked();
    ExperimentRow row;
    row.extraction_layer = e;
    row.kind = kind;
    row.filter_layer = filter.filter_layer;
    row.maps_removed = static_cast<int64_t>(filter.removed_channels.size());
    row.calibration_sets = static_cast<int64_t>(sets);
    DescribeImagesOptions d{e, static_cast<int>(c_.describe_batch), {}, model_.token_layout};
    const bool filtered = !filter.removed_channels.empty() || !filter.channel_weights.empty();
    if (filtered) {
      d.zeroings.push_back(ToChannelZeroing(filter, *model_.network, model_.token_layout));
    }
    const Tensor references = Describe(test_reference_images_, d, "references");
    // With sequence twins the span, which holds every test query, is described once.
    const Tensor span = c_.sequences.empty()
                            ? Tensor()
                            : Describe(SpanImages(), d, "test queries and the frames between");
    const Tensor queries =
        c_.sequences.empty() ? Describe(test_images_, d, "test queries") : TestRowsOf(span);
    if (!root()) return;  // the other ranks only describe
    const EvaluatedMatches evaluated = MatchTestSet(references, queries, DistanceKind::kCosine);
    const EvaluationReport& report = *evaluated.evaluation;
    row.metrics = MetricsToJson(report);
    row.outcomes = QueryOutcomesOf(evaluated.matches.matches, truth_, test_set_.queries);
    if (filtered) {
      WriteRowReport(row, filter, report, evaluated.matches.distances, evaluated.matches.matches);
    }
    Done(rows, row);
    if (!c_.sequences.empty()) SequenceTwins(rows, row, references, span, DistanceKind::kCosine);
  }

  // The matching and evaluation step of `vprfilter match` (one path for both) on the test set.
  EvaluatedMatches MatchTestSet(const Tensor& references, const Tensor& queries,
                                DistanceKind distance) const {
    PlaceDatabase database(references.dim(1));
    database.Add(references);
    TopMatchOptions match;
    match.k = kMaxRecallN;  // Recall@20
    match.window = c_.window;
    match.keep_distances = true;  // the row's report draws the distance matrix
    match.distance = distance;
    return MatchAndEvaluate(database, queries, match, &truth_, o_.cache.warning);
  }

  // Baseline i under the grid's protocol: the same test queries, references, truth and window.
  // Every rank describes its share of the baseline's images; rank 0 matches and evaluates.
  void BaselineRow(std::vector<ExperimentRow>& rows, size_t i) {
    StopIfAsked();
    const ExperimentBaseline& b = c_.baselines[i];
    const bool sequences = !c_.sequences.empty();
    const internal::Baselines::Descriptors d =
        sequences ? baselines_->Describe(i, test_set_.references, test_reference_images_, span_,
                                         SpanImages())
                  : baselines_->Describe(i, test_set_.references, test_reference_images_,
                                         test_set_.queries, test_images_);
    if (!root()) return;
    ExperimentRow row;
    row.kind = ExperimentRowKind::kBaseline;
    row.baseline = b.name;
    row.extraction_layer = b.layer;
    const Tensor queries = sequences ? TestRowsOf(d.queries) : d.queries;
    const EvaluatedMatches evaluated = MatchTestSet(d.references, queries, d.distance);
    row.metrics = MetricsToJson(*evaluated.evaluation);
    row.outcomes = QueryOutcomesOf(evaluated.matches.matches, truth_, test_set_.queries);
    Done(rows, row);
    if (sequences) SequenceTwins(rows, row, d.references, d.queries, d.distance);
  }

  void Done(std::vector<ExperimentRow>& rows, const ExperimentRow& row) {
    if (o_.row_done) o_.row_done(row);
    rows.push_back(row);
  }

  // The test queries' rows of the span's descriptors.
  Tensor TestRowsOf(const Tensor& span) const {
    const int64_t dim = span.dim(1);
    Tensor rows({static_cast<int64_t>(test_set_.queries.size()), dim});
    for (size_t k = 0; k < test_set_.queries.size(); ++k) {
      const float* from = span.data() + (test_set_.queries[k] - span_.front()) * dim;
      std::copy(from, from + dim, rows.data() + static_cast<int64_t>(k) * dim);
    }
    return rows;
  }

  // The query images of the sequence span (internal::TestSpan).
  std::vector<std::string> SpanImages() const {
    std::vector<std::string> images;
    for (int64_t q : span_) images.push_back(queries_[q]);
    return images;
  }

  // One twin of `single` per sequence option set: SeqSLAM on the span x test-reference distances
  // of the same descriptors, evaluated on the test queries that get a sequence match.
  void SequenceTwins(std::vector<ExperimentRow>& rows, const ExperimentRow& single,
                     const Tensor& references, const Tensor& span_queries, DistanceKind distance) {
    PlaceDatabase database(references.dim(1));
    database.Add(references);
    TopMatchOptions match;
    match.k = 1;
    match.window = c_.window;
    match.keep_distances = true;
    match.distance = distance;
    const Tensor distances = database.Match(span_queries, match).distances;
    for (const SequenceOptions& options : c_.sequences) {
      ExperimentRow twin = single;
      twin.sequence = options;
      twin.metrics = internal::SequenceMetrics(distances, span_, test_set_.queries, truth_, options,
                                               &twin.outcomes);
      Done(rows, twin);
    }
  }

  // DIR/reports/<E>__<kind>_<F>/: the evaluation pictures, report.html, and the method.md §9 heat
  // maps of E's arg-max positions over the test queries without and with the filter.
  void WriteRowReport(const ExperimentRow& row, const FeatureMapFilter& filter,
                      const EvaluationReport& report, const Tensor& distances,
                      const std::vector<QueryMatch>& matches) {
    const Shape& map = model_.network->OutputShape(row.extraction_layer);
    ReportInputs inputs;
    if (map.size() == 4) {
      Tensor before({map[2], map[3]}), after({map[2], map[3]});
      const int64_t batch = c_.describe_batch;
      for (size_t start = 0; start < test_images_.size(); start += batch) {
        const size_t end = std::min(test_images_.size(), start + batch);
        const Tensor pixels = LoadBatch({test_images_.begin() + start, test_images_.begin() + end},
                                        model_.preprocessing);
        const Tensor plain = model_.network->Forward(pixels, {row.extraction_layer})[0];
        const Tensor filtered = model_.network->Forward(
            pixels, {row.extraction_layer},
            {ToChannelZeroing(filter, *model_.network, model_.token_layout)})[0];
        const int64_t per_image = plain.size() / plain.dim(0);
        for (int64_t i = 0; i < plain.dim(0); ++i) {
          Accumulate(before, plain, i, per_image, map);
          Accumulate(after, filtered, i, per_image, map);
        }
      }
      inputs.heatmap_before = std::move(before);
      inputs.heatmap_after = std::move(after);
    }
    inputs.title =
        fmt::format("{}: {} | {} filter {} ({} maps removed)", c_.name, row.extraction_layer,
                    ToString(row.kind), row.filter_layer, row.maps_removed);
    inputs.summary = row.metrics;
    inputs.metrics = &report;
    inputs.distances = &distances;
    inputs.matches = &matches;
    inputs.truth = &truth_;
    inputs.query_images = test_images_;
    inputs.reference_images = test_reference_images_;
    WriteReport((fs::path(o_.out_dir) / "reports" /
                 (FileSafe(row.extraction_layer) + "__" + ToString(row.kind) + "_" +
                  FileSafe(row.filter_layer)))
                    .string(),
                inputs);
  }

  static void Accumulate(Tensor& heat, const Tensor& output, int64_t image, int64_t per_image,
                         const Shape& map) {
    Tensor one({map[1], map[2], map[3]},
               std::vector<float>(output.data() + image * per_image,
                                  output.data() + (image + 1) * per_image));
    const Tensor counts = ArgmaxHeatmap(one);
    for (int64_t k = 0; k < heat.size(); ++k) heat.data()[k] += counts.data()[k];
  }

  Tensor Describe(const std::vector<std::string>& images, const DescribeImagesOptions& d,
                  const std::string& what) {
    // Over the ranks in whole batches (one process: all here); rank 0 gets every row in order.
    const size_t batch = static_cast<size_t>(std::max<int64_t>(d.batch_size, 1));
    const ItemBlock share = BlockOfRank(images.size(), batch, comm_.rank(), comm_.size());
    DescribeProgress p{what, d.layer, 0, share.size()};
    if (o_.describe_progress) o_.describe_progress(p);
    return RowsOnRanks(o_.communicator, images.size(), batch, [&](const ItemBlock& b) {
      return DescribeImagesCached(*model_.network, model_.preprocessing,
                                  {images.begin() + b.begin, images.begin() + b.end}, d, model_key_,
                                  o_.cache, [&](size_t done) {
                                    if (o_.describe_progress) {
                                      p.done = done;
                                      o_.describe_progress(p);
                                    }
                                    StopIfAsked();  // a stopped describe is repeated
                                  });
    });
  }

  const ExperimentConfig& c_;
  const ExperimentOptions& o_;
  Communicator& comm_;
  Model model_;
  std::string model_key_;
  std::vector<std::string> queries_, references_;
  ExperimentTestSet test_set_;
  std::vector<int64_t> span_;  // the sequence span: test queries and the frames between them
  std::vector<std::string> test_images_, test_reference_images_;
  GroundTruth truth_;
  std::vector<CalibrationSet> sets_;
  std::optional<internal::Baselines> baselines_;  // made after the test set, before the grid
};

}  // namespace

ExperimentResult RunExperiment(const ExperimentConfig& config, const ExperimentOptions& options) {
  if (options.out_dir.empty()) throw Error("ExperimentOptions::out_dir is required");
  ExperimentRunner runner(config, options);
  ExperimentResult result;
  result.test_set = runner.test_set();
  result.rows = runner.Run();
  if (!runner.root()) return result;
  internal::CompareRows(config, result.rows);
  result.files = WriteExperimentOutputs(config, result.test_set, result.rows, options.out_dir);
  return result;
}

}  // namespace vprfilter
