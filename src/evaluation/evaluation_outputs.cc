#include "vprfilter/evaluation/evaluation_outputs.h"

#include <cmath>
#include <filesystem>

#include <fmt/format.h>

#include "vprfilter/core/atomic_file.h"
#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

std::string Number(double value) {
  if (std::isnan(value)) return "nan";
  return fmt::format("{:.9g}", value);
}

std::string Metric(double value) {
  return std::isnan(value) ? "n/a" : fmt::format("{:.4f}", value);
}

}  // namespace

void PrepareOutputDir(const std::string& dir, const std::string& what) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_directory(dir, ec)) {
    throw Error(what + " " + dir + ": exists and is not a directory");
  }
  fs::create_directories(dir, ec);
  if (ec) throw Error(what + " " + dir + ": cannot create the directory: " + ec.message());
}

nlohmann::json EvaluationProtocol(const nlohmann::json& ground_truth, int64_t window,
                                  const std::string& queries,
                                  const std::vector<int64_t>& query_indices) {
  return {{"ground_truth", ground_truth},
          {"window", window},
          {"queries", queries.empty() ? "all" : queries},
          {"query_indices", query_indices}};
}

nlohmann::json SummaryJson(const EvaluationReport& report, const nlohmann::json& protocol,
                           const std::vector<int64_t>& query_indices) {
  nlohmann::json summary = MetricsToJson(report);
  std::vector<int64_t> original;
  for (const int64_t i : report.queries_without_match) original.push_back(query_indices.at(i));
  summary["queries_without_match"] = original;
  summary["protocol"] = protocol;
  return summary;
}

void WritePrCsv(const std::string& path, const PrCurve& curve) {
  std::string text = "threshold,precision,recall,tp,fp,fn\n";
  for (const PrPoint& p : curve.points) {
    text += fmt::format("{},{},{},{},{},{}\n", Number(p.threshold), Number(p.precision),
                        Number(p.recall), p.tp, p.fp, p.fn);
  }
  WriteFileAtomically(path, text);
}

void WriteMatchesCsv(const std::string& path, const std::vector<QueryMatch>& matches,
                     const std::vector<int64_t>& query_indices, const GroundTruth* truth,
                     int64_t k) {
  AtomicFileWriter writer(path, false);
  std::ofstream& out = writer.stream();
  out << "query,best_reference,distance,quality" << (truth != nullptr ? ",correct" : "")
      << ",top\n";
  for (const QueryMatch& m : matches) {
    out << query_indices.at(m.query) << ',' << m.best << ',' << Number(m.distance) << ','
        << Number(m.quality);
    if (truth != nullptr) out << ',' << (truth->IsMatch(m.best, m.query) ? 1 : 0);
    out << ',';
    const size_t n = std::min(m.top.size(), static_cast<size_t>(k));
    for (size_t i = 0; i < n; ++i) out << (i > 0 ? " " : "") << m.top[i];
    out << '\n';
  }
  writer.Commit();
}

void WriteEvaluationFiles(const std::string& dir, const nlohmann::json& summary,
                          const EvaluationReport& report) {
  const std::filesystem::path d(dir);
  WritePrCsv((d / "pr_paper.csv").string(), report.paper);
  WritePrCsv((d / "pr_standard.csv").string(), report.standard.curve);
  // nlohmann writes NaN as null, which is what docs/metrics.md promises for 0/0.
  WriteFileAtomically((d / "summary.json").string(), summary.dump(2) + "\n");
}

std::string FormatMetrics(const EvaluationReport& r) {
  std::string text = fmt::format("queries {}  references {}  with a true match {}\n", r.num_queries,
                                 r.num_references, r.queries_with_match);
  text += fmt::format("paper PR (quality):   max F1 {} (fixed thresholds {}), floor 2a/(1+a) {}\n",
                      Metric(r.paper.max_f1), Metric(r.paper_fixed.max_f1), Metric(r.f1_floor));
  for (const RecallAtN& n : r.recall_at_n) {
    text += fmt::format("recall_at_{:<2} {} ({}/{} queries with a true match)\n", n.n,
                        Metric(n.recall), n.hits, n.denominator);
  }
  text += fmt::format("F1 from R@1 (precision 1, recall R@1, as the paper converts NetVLAD): {}\n",
                      Metric(r.f1_from_recall_at_1));
  text += fmt::format("standard PR (1 - d):  AUPRC {}, R@100P {}, max F1 {}\n",
                      Metric(r.standard.auprc), Metric(r.standard.recall_at_100_precision),
                      Metric(r.standard.curve.max_f1));
  return text;
}

}  // namespace vprfilter
