// vprfilter match: describe a reference and a query folder, match every query (method.md §6) and,
// with a ground truth, evaluate (method.md §7). Outputs in --out DIR, see docs/cli.md.

#include <filesystem>

#include <fmt/format.h>

#include "commands.h"
#include "evaluation_outputs.h"
#include "ground_truth_options.h"
#include "model_options.h"
#include "option_binding.h"
#include "progress_output.h"
#include "vprfilter/core/atomic_file.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/descriptors/descriptor_cache.h"
#include "vprfilter/evaluation/metrics.h"
#include "vprfilter/evaluation/report.h"
#include "vprfilter/matching/top_matches.h"
#include "vprfilter/model/model_identity.h"
#include "vprfilter/preprocessing/image_folder.h"

namespace vprfilter::cli {
namespace {

struct MatchFlags {
  ModelFlags model;
  GroundTruthFlags truth;
  std::string layer, reference, query, out, filter, cache_dir;
  int batch = 16;
  int64_t top = 20;
  bool top_only = false, no_cache = false, quiet = false, force = false, report = false;
};

// Without --top-only the full matrix is an output (distances.npy) and must be held; above this
// many distances (1 GiB of float32) we point out that --top-only would not need it.
constexpr int64_t kLargeMatrix = int64_t{1} << 28;

void RunMatch(const MatchFlags& f) {
  if (f.top < 1) throw Error("--top must be >= 1, got " + std::to_string(f.top));
  f.truth.Validate();
  // Everything that can fail cheaply fails before the network runs: folders, ground truth shape,
  // query subset, layer, filter.
  const std::vector<std::string> references = ListImages(f.reference);
  const std::vector<std::string> all_queries = ListImages(f.query);
  const std::vector<int64_t> indices = f.truth.QueryIndices(all_queries.size());
  const std::optional<GroundTruth> truth =
      f.truth.Load(references.size(), all_queries.size(), indices);
  std::vector<std::string> queries;
  for (const int64_t i : indices) queries.push_back(all_queries[i]);

  Model model = LoadModel(f.model.ToSource(), NetworkOptions{f.model.threads});
  model.network->OutputShape(f.layer);  // unknown layer: Error before any image is read
  DescribeOptions options;
  options.layer = f.layer;
  options.batch_size = f.batch;
  if (!f.filter.empty()) {
    options.zeroings.push_back(LoadFilterFlag(f.filter, f.force, model, f.layer));
  }
  if (std::filesystem::exists(f.out) && !std::filesystem::is_directory(f.out)) {
    throw Error("--out " + f.out + ": exists and is not a directory");
  }

  DescriptorCacheOptions cache;
  cache.dir = f.cache_dir;
  cache.enabled = !f.no_cache;
  cache.warning = PrintWarning;
  // Hashing large weights takes a noticeable time: only when the cache is used.
  const std::string model_key = cache.enabled ? ModelIdentityKey(IdentifyModel(model)) : "";
  const auto describe = [&](const std::vector<std::string>& images, const std::string& what) {
    ProgressReporter progress("describe " + what, images.size(), f.quiet);
    return DescribeImagesCached(*model.network, model.preprocessing, images, options, model_key,
                                cache, [&](size_t done) { progress.Update(done); });
  };
  const Tensor reference_desc = describe(references, "references");
  const Tensor query_desc = describe(queries, "queries");

  TopMatchOptions match_options;
  // Recall@20 needs 20 nearest references whatever --top asks to print.
  match_options.top_n = std::max<int64_t>(f.top, 20);
  match_options.window = f.truth.Window();
  match_options.keep_distances = !f.top_only;
  if (!f.top_only && query_desc.dim(0) * reference_desc.dim(0) > kLargeMatrix && !f.quiet) {
    fmt::print(stderr,
               "note: keeping the {} x {} distance matrix for distances.npy; --top-only "
               "would hold one block of {} references at a time\n",
               query_desc.dim(0), reference_desc.dim(0), match_options.block_size);
  }
  const TopMatchResult result = BlockedTopMatches(query_desc, reference_desc, match_options);
  if (result.zero_norm_count > 0) {
    fmt::print(stderr, "warning: {} zero-norm descriptors (distance 1 to everything)\n",
               result.zero_norm_count);
  }

  // Created only now, so a run that fails earlier leaves no output folder behind.
  PrepareOutputDir(f.out);
  const std::filesystem::path dir(f.out);
  if (!f.top_only) WriteNpy((dir / "distances.npy").string(), result.distances);
  WriteMatchesCsv((dir / "matches.csv").string(), result.matches, indices,
                  truth ? &*truth : nullptr, f.top);
  nlohmann::json protocol = f.truth.ProtocolJson(indices);
  protocol["sources"] = {{"reference", f.reference},
                         {"query", f.query},
                         {"layer", f.layer},
                         {"model", model.name},
                         {"model_files", model.files}};
  protocol["filter"] = f.filter.empty() ? nlohmann::json(nullptr) : nlohmann::json(f.filter);
  if (truth) {
    const EvaluationReport report = Evaluate(result.matches, *truth);
    PrintMetrics(report);
    const nlohmann::json summary = SummaryJson(report, protocol, indices);
    WriteEvaluationFiles(f.out, summary, report);
    if (f.report) {
      ReportInputs inputs;
      inputs.title = "vprfilter match: " + f.query + " against " + f.reference + " at " + f.layer;
      inputs.summary = summary;
      inputs.metrics = &report;
      inputs.distances = f.top_only ? nullptr : &result.distances;
      inputs.matches = &result.matches;
      inputs.truth = &*truth;
      inputs.query_images = queries;
      inputs.reference_images = references;
      WriteReport((dir / "report").string(), inputs);
    }
  } else {
    const nlohmann::json summary = {{"num_references", reference_desc.dim(0)},
                                    {"num_queries", query_desc.dim(0)},
                                    {"protocol", protocol}};
    WriteFileAtomically((dir / "summary.json").string(), summary.dump(2) + "\n");
  }
  if (!f.quiet) {
    fmt::print(stderr, "matched {} queries against {} references into {}\n", query_desc.dim(0),
               reference_desc.dim(0), f.out);
  }
}

}  // namespace

void RegisterMatch(CLI::App& app) {
  auto* command = app.add_subcommand("match",
                                     "Describe a reference and a query folder, match each query "
                                     "(method.md §6) and evaluate with a "
                                     "ground truth (method.md §7)");
  auto f = std::make_shared<MatchFlags>();
  AddModelFlags(*command, f->model);
  command->add_option("--layer", f->layer, "Extraction layer name (see `vprfilter info`)")
      ->required();
  command->add_option("--reference", f->reference, "Reference image folder (natural sort order)")
      ->required();
  command->add_option("--query", f->query, "Query image folder (natural sort order)")->required();
  command
      ->add_option("--out", f->out,
                   "Output folder: distances.npy, matches.csv, summary.json (+ pr_paper.csv, "
                   "pr_standard.csv with a ground truth)")
      ->required();
  AddGroundTruthFlags(*command, f->truth);
  command->add_option("--top", f->top, "Nearest references listed per query (default 20)");
  command->add_flag("--report", f->report,
                    "Also write OUT/report/: PR curves, distance matrix and match examples as "
                    "PNG, and a self-contained report.html (needs a ground truth)");
  command->add_flag("--top-only", f->top_only,
                    "Keep only the top matches (blocked, constant memory); no distances.npy");
  command->add_option("--batch", f->batch, "Images per forward pass (default 16)");
  command->add_option("--filter", f->filter, "Feature-map filter JSON applied while describing");
  command->add_flag("--force", f->force,
                    "Use --filter even if it was calibrated for other model weights");
  command->add_option(
      "--cache-dir", f->cache_dir,
      "Descriptor cache folder (default ${XDG_CACHE_HOME:-$HOME/.cache}/vprfilter)");
  command->add_flag("--no-cache", f->no_cache, "Neither read nor write the descriptor cache");
  command->add_flag("--quiet", f->quiet, "No progress output");
  command->callback([f]() { RunMatch(*f); });
}

}  // namespace vprfilter::cli
