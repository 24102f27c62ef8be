#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <optional>
#include <utility>
#include <vector>

#include "commands.h"
#include "interrupt.h"
#include "model_options.h"
#include "option_binding.h"
#include "parallel_cli.h"
#include "progress_output.h"
#include "test_hold.h"
#include "vprfilter/core/error.h"
#include "vprfilter/experiment/experiment.h"

namespace vprfilter::cli {
namespace {

struct ExperimentFlags {
  std::string config;
  ExperimentOptions options;  // --out, --cache-dir, --threads write into it
  std::string precision = ToString(NetworkOptions{}.precision);
  bool no_cache = false, quiet = false;
};

// Every column as wide as its header or widest cell, so that no header is cut; the two name
// columns left-aligned, the figures right-aligned. The notes follow the table.
void PrintTable(const ExperimentTable& table) {
  std::vector<size_t> widths;
  for (const std::string& header : table.headers) widths.push_back(header.size());
  for (const auto& cells : table.cells) {
    for (size_t i = 0; i < cells.size(); ++i) widths[i] = std::max(widths[i], cells[i].size());
  }
  auto line = [&](const std::vector<std::string>& cells) {
    std::string text;
    for (size_t i = 0; i < cells.size(); ++i) {
      if (i > 0) text += "  ";
      text += i < 2 ? fmt::format("{:<{}}", cells[i], widths[i])
                    : fmt::format("{:>{}}", cells[i], widths[i]);
    }
    fmt::print("{}\n", text);
  };
  line(table.headers);
  for (const auto& cells : table.cells) line(cells);
  for (const std::string& note : table.notes) fmt::print("{}\n", note);
}

void RunExperimentCommand(const ExperimentFlags& f) {
  const ExperimentConfig config = ReadExperimentConfig(f.config);
  ExperimentOptions options = f.options;
  options.network.precision = ComputePrecisionFromString(f.precision);
  options.cache.enabled = !f.no_cache;
  options.cache.warning = PrintWarning;
  options.communicator = communicator();
  std::optional<ProgressReporter> describing;
  if (!f.quiet && IsRootRank()) {
    options.calibration_started = [](const CalibrationStart& s) {
      fmt::print(stderr, "calibrating {} -> {} on {} sets\n", s.filter_layer, s.extract_layer,
                 s.sets);
    };
    options.calibration_progress = PrintCalibrationProgress;
    options.describe_progress = [&describing](const DescribeProgress& p) {
      if (p.done == 0) {
        describing.emplace("describe " + p.what + " at " + p.layer, p.total);
      } else if (describing) {
        describing->Update(p.done);
      }
    };
    options.row_done = [](const ExperimentRow& r) {
      const nlohmann::json& f1 = r.metrics.value("max_f1_paper", nlohmann::json());
      const std::string value =
          f1.is_number() ? fmt::format("{:.4f}", f1.get<double>()) : f1.dump();
      // A sequence twin says so after the row's own name.
      const std::string twin = !r.sequence ? ""
                               : r.sequence->placement == SequencePlacement::kCausal
                                   ? " + SeqSLAM causal"
                                   : " + SeqSLAM";
      if (r.kind == ExperimentRowKind::kBaseline) {
        fmt::print(stderr, "baseline {}{}: max F1 (paper) {}\n", r.baseline, twin, value);
        return;
      }
      fmt::print(stderr, "{} | {} {}{} ({} maps): max F1 (paper) {}\n", r.extraction_layer,
                 ToString(r.kind), r.filter_layer, twin, r.maps_removed, value);
    };
  }
  options.calibration_progress = WithTestHold(std::move(options.calibration_progress));
  const ScopedInterruptHandler interrupt;
  options.should_stop = interrupt.should_stop();
  ExperimentResult result;
  try {
    result = RunExperiment(config, options);
  } catch (const Stopped&) {
    // Finished filters are reused and a stopped calibration resumes from its checkpoint.
    throw Interrupted("interrupted (" + Interrupted::SignalName() +
                      "): experiment stopped; the same command continues it:\n  " +
                      CommandLineWith(""));
  }
  if (!IsRootRank()) return;
  PrintTable(MakeExperimentTable(config, result.rows));
  fmt::print("wrote in {}: {}, reports/, filters/\n", options.out_dir,
             fmt::join(result.files, ", "));
}

}  // namespace

void RegisterExperiment(CLI::App& app) {
  auto* c = app.add_subcommand(
      "experiment",
      "The paper's experiment grid on one dataset from a JSON config (docs/experiment.md)");
  auto f = std::make_shared<ExperimentFlags>();
  c->add_option("CONFIG", f->config, "Experiment config (JSON)")->required();
  AddBoundOption(*c, "--out", f->options.out_dir, "ExperimentOptions::out_dir",
                 "Output folder (tables, charts, reports, calibrated filters)")
      ->required();
  AddBoundOption(*c, "--cache-dir", f->options.cache.dir, "DescriptorCacheOptions::dir",
                 "Descriptor cache (default ${XDG_CACHE_HOME:-$HOME/.cache}/vprfilter)");
  c->add_flag("--no-cache", f->no_cache, "Neither read nor write the descriptor cache");
  AddBoundOption(*c, "--threads", f->options.network.num_threads, "NetworkOptions::num_threads",
                 "Threads for the forward pass (0: all cores)");
  AddPrecisionFlag(*c, f->precision);
  c->add_flag("--quiet", f->quiet, "No progress output");
  c->callback([f]() { RunExperimentCommand(*f); });
}

}  // namespace vprfilter::cli
