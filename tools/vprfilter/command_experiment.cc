#include <fmt/format.h>
#include <fmt/ranges.h>

#include "commands.h"
#include "vprfilter/core/error.h"
#include "vprfilter/experiment/experiment.h"

namespace vprfilter::cli {
namespace {

struct ExperimentFlags {
  std::string config, out, cache_dir;
  bool no_cache = false, quiet = false;
  int threads = 0;
};

void RunExperimentCommand(const ExperimentFlags& f) {
  const ExperimentConfig config = ReadExperimentConfig(f.config);
  ExperimentOptions options;
  options.out_dir = f.out;
  options.cache.dir = f.cache_dir;
  options.cache.enabled = !f.no_cache;
  options.quiet = f.quiet;
  options.network.num_threads = f.threads;
  const ExperimentResult result = RunExperiment(config, options);
  fmt::print("{:<16} {:<34} {:>6} {:>10} {:>8} {:>8} {:>8}\n", "extraction", "configuration",
             "maps", "maxF1 pap", "floor", "R@1", "AUPRC");
  auto number = [](const nlohmann::json& v) {
    return v.is_number() ? fmt::format("{:.4f}", v.get<double>()) : std::string("n/a");
  };
  for (const ExperimentRow& r : result.rows) {
    fmt::print("{:<16} {:<34} {:>6} {:>10} {:>8} {:>8} {:>8}\n", r.extraction_layer,
               ConfigurationName(r), r.maps_removed,
               number(r.metrics.value("max_f1_paper", nlohmann::json())),
               number(r.metrics.value("f1_floor", nlohmann::json())),
               number(r.metrics.value("recall_at_1", nlohmann::json())),
               number(r.metrics.value("auprc", nlohmann::json())));
  }
  fmt::print("wrote in {}: {}, reports/, filters/\n", f.out, fmt::join(result.files, ", "));
}

}  // namespace

void RegisterExperiment(CLI::App& app) {
  auto* c = app.add_subcommand(
      "experiment",
      "The paper's experiment grid on one dataset from a JSON config (docs/experiment.md)");
  auto f = std::make_shared<ExperimentFlags>();
  c->add_option("CONFIG", f->config, "Experiment config (JSON)")->required();
  c->add_option("--out", f->out, "Output folder (tables, charts, reports, calibrated filters)")
      ->required();
  c->add_option("--cache-dir", f->cache_dir,
                "Descriptor cache (default ${XDG_CACHE_HOME:-$HOME/.cache}/vprfilter)");
  c->add_flag("--no-cache", f->no_cache, "Neither read nor write the descriptor cache");
  c->add_option("--threads", f->threads, "Threads for the forward pass (default: all cores)");
  c->add_flag("--quiet", f->quiet, "No progress output");
  c->callback([f]() { RunExperimentCommand(*f); });
}

}  // namespace vprfilter::cli
