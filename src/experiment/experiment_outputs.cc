#include "experiment_outputs.h"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>

#include "experiment_baselines.h"
#include "experiment_charts.h"
#include "vprfilter/core/atomic_file.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/paths.h"

namespace vprfilter {
namespace {

using nlohmann::json;

// The comparison columns appended to results.csv: empty where the row has no comparison.
const char kComparisonCsvHeader[] =
    ",max_f1_at_floor,delta_recall_at_1,delta_recall_at_1_lower,delta_recall_at_1_upper,"
    "delta_max_f1_paper,delta_max_f1_paper_lower,delta_max_f1_paper_upper,mcnemar_p_no_filter,"
    "mcnemar_p_random_control";

std::string ComparisonCsv(const ExperimentRow& r) {
  auto number = [](double v, bool p_value) {
    if (std::isnan(v)) return std::string("n/a");
    return p_value ? fmt::format("{:.4g}", v) : fmt::format("{:.4f}", v);
  };
  std::string csv = fmt::format(",{}", internal::MaxF1AtFloor(r) ? 1 : 0);
  for (const bool max_f1 : {false, true}) {
    if (!r.vs_no_filter) {
      csv += ",,,";
      continue;
    }
    const BootstrapInterval& i = max_f1 ? r.vs_no_filter->max_f1 : r.vs_no_filter->recall_at_1;
    csv += fmt::format(",{},{},{}", number(i.delta, false), number(i.lower, false),
                       number(i.upper, false));
  }
  for (const auto* c : {&r.vs_no_filter, &r.vs_random_control}) {
    csv += fmt::format(",{}", *c ? number((*c)->mcnemar.p_value, true) : "");
  }
  return csv;
}

// results.json's record of a comparison: the figures and the row compared against.
json ComparisonJson(const PairedComparison& c, const std::vector<ExperimentRow>& rows,
                    int64_t against) {
  json j = PairedComparisonToJson(c);
  const ExperimentRow& a = rows[static_cast<size_t>(against)];
  j["against"] = {{"row", against},
                  {"extraction_layer", a.extraction_layer},
                  {"configuration", ConfigurationName(a)}};
  return j;
}

// "180 test queries (20 dropped: 17 dark, 3 duplicate) against 200 references".
std::string DescribeTestSet(const ExperimentTestSet& t) {
  std::string dropped;
  if (!t.excluded_dark.empty() || !t.excluded_duplicate.empty()) {
    dropped = fmt::format(" ({} dropped: {} dark, {} duplicate)",
                          t.excluded_dark.size() + t.excluded_duplicate.size(),
                          t.excluded_dark.size(), t.excluded_duplicate.size());
  }
  return fmt::format("{} test queries{} against {} references", t.queries.size(), dropped,
                     t.references.size());
}

json TestSetJson(const ExperimentTestSet& t) {
  return {{"queries", t.queries},
          {"references", t.references},
          {"excluded_dark", t.excluded_dark},
          {"excluded_duplicate", t.excluded_duplicate}};
}

}  // namespace

std::string SetCount(int64_t sets) { return fmt::format("{} set{}", sets, sets == 1 ? "" : "s"); }

const char* ToString(ExperimentRowKind kind) {
  switch (kind) {
    case ExperimentRowKind::kNone:
      return "none";
    case ExperimentRowKind::kSameLayer:
      return "same-layer";
    case ExperimentRowKind::kEarly:
      return "early";
    case ExperimentRowKind::kRandom:
      return "random";
    case ExperimentRowKind::kCalibrationCount:
      return "calibration-count";
    case ExperimentRowKind::kBaseline:
      return "baseline";
    case ExperimentRowKind::kSoft:
      return "soft";
    case ExperimentRowKind::kSoftRandom:
      return "soft-random";
    case ExperimentRowKind::kSoftHard:
      return "soft-hard";
  }
  return "?";
}

ExperimentRowKind ExperimentRowKindFromString(const std::string& text) {
  for (ExperimentRowKind kind :
       {ExperimentRowKind::kNone, ExperimentRowKind::kSameLayer, ExperimentRowKind::kEarly,
        ExperimentRowKind::kRandom, ExperimentRowKind::kCalibrationCount,
        ExperimentRowKind::kBaseline, ExperimentRowKind::kSoft, ExperimentRowKind::kSoftRandom,
        ExperimentRowKind::kSoftHard}) {
    if (text == ToString(kind)) return kind;
  }
  throw Error("experiment row kind '" + text +
              "': expected none, same-layer, early, random, calibration-count, baseline, soft, "
              "soft-random or soft-hard");
}

std::string MatchingSuffix(const ExperimentRow& r) {
  if (!r.sequence) return "";
  return r.sequence->placement == SequencePlacement::kCausal ? " + SeqSLAM causal" : " + SeqSLAM";
}

std::string ConfigurationName(const ExperimentRow& r) {
  if (r.sequence) {
    ExperimentRow single = r;
    single.sequence.reset();
    return ConfigurationName(single) + MatchingSuffix(r);
  }
  if (r.kind == ExperimentRowKind::kNone) return "no filter";
  if (r.kind == ExperimentRowKind::kBaseline) return r.baseline;
  if (r.kind == ExperimentRowKind::kCalibrationCount) {
    return fmt::format("{} filter, {}", r.filter_layer, SetCount(r.calibration_sets));
  }
  return fmt::format("{} {}", ToString(r.kind), r.filter_layer);
}

std::string FileSafe(std::string name) {
  for (char& ch : name) {
    if (!std::isalnum(static_cast<unsigned char>(ch)) && ch != '-' && ch != '_') ch = '_';
  }
  return name;
}

std::vector<std::string> WriteExperimentOutputs(const ExperimentConfig& config,
                                                const ExperimentTestSet& test_set,
                                                const std::vector<ExperimentRow>& rows,
                                                const std::string& out_dir) {
  const std::filesystem::path dir(out_dir);
  std::string md = fmt::format(
      "# {}\n\nreference {}, query {}, frame tolerance {}, window {}, {} calibration queries; "
      "{}. Metrics as in docs/metrics.md.\n\n|",
      config.name, config.reference_dir, config.query_dir, config.gt_tolerance, config.window,
      config.calibration_queries.size(), DescribeTestSet(test_set));
  const ExperimentTable table = MakeExperimentTable(config, rows);
  for (const std::string& header : table.headers) md += fmt::format(" {} |", header);
  md += "\n|";
  for (size_t i = 0; i < table.headers.size(); ++i) md += "---|";
  md += "\n";
  for (const std::vector<std::string>& cells : table.cells) {
    md += "|";
    for (const std::string& cell : cells) md += fmt::format(" {} |", cell);
    md += "\n";
  }
  for (const std::string& note : table.notes) md += "\n" + note + "\n";
  std::string csv =
      "extraction_layer,kind,filter_layer,maps_removed,calibration_sets,baseline,sequence";
  for (const auto& [key, header] : internal::MetricColumns()) csv += fmt::format(",{}", key);
  csv += kComparisonCsvHeader;
  csv += "\n";
  json all = json::array();
  for (const ExperimentRow& r : rows) {
    csv += fmt::format("{},{},{},{},{},{},{}", r.extraction_layer, ToString(r.kind), r.filter_layer,
                       r.maps_removed, r.calibration_sets, r.baseline,
                       r.sequence ? ToString(r.sequence->placement) : "");
    for (const auto& [key, header] : internal::MetricColumns()) {
      // (fmt rather than "," + std::string: GCC 12 warns falsely (-Wrestrict) on the latter)
      csv += fmt::format(",{}", internal::MetricCell(r.metrics.value(key, json())));
    }
    csv += ComparisonCsv(r);
    csv += "\n";
    json record = {{"extraction_layer", r.extraction_layer},
                   {"kind", ToString(r.kind)},
                   {"filter_layer", r.filter_layer},
                   {"maps_removed", r.maps_removed},
                   {"calibration_sets", r.calibration_sets},
                   {"metrics", r.metrics},
                   {"max_f1_at_floor", internal::MaxF1AtFloor(r)}};
    json comparisons = json::object();
    if (r.vs_no_filter) {
      comparisons["no_filter"] = ComparisonJson(*r.vs_no_filter, rows, r.no_filter_row);
    }
    if (r.vs_random_control) {
      comparisons["random_control"] =
          ComparisonJson(*r.vs_random_control, rows, r.random_control_row);
    }
    record["comparisons"] = std::move(comparisons);
    if (r.sequence) record["sequence"] = SequenceOptionsToJson(*r.sequence);
    if (r.kind == ExperimentRowKind::kBaseline) {
      for (const ExperimentBaseline& b : config.baselines) {
        if (b.name == r.baseline) record["baseline"] = internal::BaselineToJson(b);
      }
    }
    all.push_back(std::move(record));
  }
  WriteFileAtomically((dir / "results.md").string(), md);
  WriteFileAtomically((dir / "results.csv").string(), csv);
  WriteFileAtomically((dir / "results.json").string(),
                      json{{"experiment", config.name},
                           {"config", config.config_path},
                           {"tool_version", ToolkitVersion()},
                           {"test_set", TestSetJson(test_set)},
                           {"comparison", PairedBootstrapOptionsToJson(config.comparison)},
                           {"rows", all}}
                          .dump(2));
  std::vector<std::string> written = {"results.md", "results.csv", "results.json"};
  for (std::string& chart : WriteExperimentCharts(rows, out_dir))
    written.push_back(std::move(chart));
  return written;
}

}  // namespace vprfilter
