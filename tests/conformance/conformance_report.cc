#include "conformance_report.h"

#include <algorithm>
#include <fstream>
#include <sstream>

#include "vprfilter/core/error.h"

namespace vprfilter::conformance {
namespace {

std::string Trim(const std::string& text) {
  const size_t begin = text.find_first_not_of(" \t\r");
  if (begin == std::string::npos) return "";
  return text.substr(begin, text.find_last_not_of(" \t\r") - begin + 1);
}

// The lines of `path` without comments and blanks, each with its line number.
std::vector<std::pair<int, std::string>> DataLines(const std::string& path) {
  std::ifstream file(path);
  if (!file) throw Error(path + ": cannot open");
  std::vector<std::pair<int, std::string>> lines;
  std::string line;
  for (int number = 1; std::getline(file, line); ++number) {
    line = Trim(line.substr(0, line.find('#')));
    if (!line.empty()) lines.emplace_back(number, line);
  }
  return lines;
}

struct Counts {
  int pass = 0, fail = 0, refused = 0, excluded = 0;
  int total() const { return pass + fail + refused + excluded; }
  void Add(Outcome outcome) {
    (outcome == Outcome::kPass      ? pass
     : outcome == Outcome::kFail    ? fail
     : outcome == Outcome::kRefused ? refused
                                    : excluded)++;
  }
};

std::string CountsText(const Counts& c) {
  return std::to_string(c.pass) + " passed, " + std::to_string(c.fail) + " failed, " +
         std::to_string(c.refused) + " refused, " + std::to_string(c.excluded) + " excluded";
}

const std::string& OpOf(const NodeTestInfo& test) {
  static const std::string unknown = "(none)";
  return test.op.empty() ? unknown : test.op;
}

}  // namespace

std::set<std::string> ReadOpList(const std::string& path) {
  std::set<std::string> ops;
  for (const auto& [number, op] : DataLines(path)) {
    if (!ops.insert(op).second) {
      throw Error(path + ":" + std::to_string(number) + ": op '" + op + "' is listed twice");
    }
  }
  return ops;
}

std::vector<KnownLimit> ReadKnownLimits(const std::string& path) {
  std::vector<KnownLimit> limits;
  for (const auto& [number, line] : DataLines(path)) {
    const size_t bar = line.find('|');
    KnownLimit limit;
    if (bar != std::string::npos) limit = {Trim(line.substr(0, bar)), Trim(line.substr(bar + 1))};
    if (limit.fragment.empty() || limit.why.empty()) {
      throw Error(path + ":" + std::to_string(number) +
                  ": expected 'message fragment | why it is accepted'");
    }
    limits.push_back(limit);
  }
  return limits;
}

bool AllOpsClaimed(const NodeTestInfo& test, const std::set<std::string>& claimed) {
  return !test.ops.empty() &&
         std::includes(claimed.begin(), claimed.end(), test.ops.begin(), test.ops.end());
}

const KnownLimit* AcceptedBy(const Result& result, const std::vector<KnownLimit>& limits) {
  if (result.outcome != Outcome::kRefused) return nullptr;
  for (const KnownLimit& limit : limits) {
    if (result.reason.find(limit.fragment) != std::string::npos) return &limit;
  }
  return nullptr;
}

bool Gate(const std::vector<NodeTestInfo>& tests, const Results& results,
          const std::set<std::string>& claimed, const std::vector<KnownLimit>& limits,
          std::ostream& out) {
  out << "Node tests whose ops are all claimed. Inputs after a test's first are bound as "
         "constants\n(initializers holding their test data): the engine takes one runtime "
         "input.\n\n";
  std::map<std::string, Counts> per_op;
  Counts total;
  std::map<std::string, int> matched;
  std::vector<std::string> problems;
  for (const NodeTestInfo& test : tests) {
    if (!AllOpsClaimed(test, claimed)) continue;
    const Result& r = results.at(test.name);
    per_op[OpOf(test)].Add(r.outcome);
    total.Add(r.outcome);
    const KnownLimit* limit = AcceptedBy(r, limits);
    if (limit != nullptr) ++matched[limit->fragment];
    const bool ok = r.outcome == Outcome::kPass || r.outcome == Outcome::kExcluded || limit;
    out << (ok ? "ok     " : "FAILED ") << OutcomeName(r.outcome) << " " << test.name
        << (r.reason.empty() ? "" : ": " + r.reason) << (limit ? " [known limit]" : "")
        << BoundText(r) << "\n";
    if (!ok) problems.push_back(test.name + " " + OutcomeName(r.outcome) + ": " + r.reason);
  }
  for (const KnownLimit& limit : limits) {
    if (!matched.count(limit.fragment)) {
      problems.push_back("known limit '" + limit.fragment +
                         "' matches no refusal any more: remove it from the known limits");
    }
  }
  out << "\nper op (tests whose ops are all claimed):\n";
  for (const auto& [op, c] : per_op) out << "  " << op << ": " << CountsText(c) << "\n";
  out << "total: " << total.total() << " tests, " << CountsText(total) << "\n";
  for (const std::string& p : problems) out << "problem: " << p << "\n";
  out << (problems.empty() ? "onnx_conformance: OK\n" : "onnx_conformance: FAILED\n");
  return problems.empty();
}

bool InTable(const NodeTestInfo& test, const TableInputs& in) {
  return in.claimed.count(test.op) || in.table_ops.count(test.op);
}

std::string ConformanceTable(const TableInputs& in) {
  std::set<std::string> ops = in.claimed;
  ops.insert(in.table_ops.begin(), in.table_ops.end());
  std::map<std::string, std::vector<const NodeTestInfo*>> by_op;
  Counts gate;
  for (const NodeTestInfo& test : in.tests) {
    if (InTable(test, in)) by_op[test.op].push_back(&test);
    if (AllOpsClaimed(test, in.claimed)) gate.Add(in.results.at(test.name).outcome);
  }
  std::ostringstream md;
  md << "# ONNX conformance: the backend node tests\n\n"
     << "<!-- Generated by tests/conformance/onnx_conformance_runner; do not edit. -->\n"
     << "Generated by `build/tests/conformance/onnx_conformance_runner --table "
        "docs/onnx_conformance.md`;\nctest `onnx_conformance_table` fails when this file differs "
        "from what the runner writes.\n\n"
     << "ONNX's own backend node tests (Debian `libonnx-testdata`, " << in.tests.size()
     << " test folders in\n`" << in.data_dir << "`) are each one small model with input and "
     << "output tensors.\nThe runner (tests/conformance/) imports a test's model with "
        "`ImportOnnx`, runs `Network::Forward`\non input 0 and compares every graph output with "
        "ONNX's tolerance (`numpy.testing.assert_allclose`,\nrtol 1e-3, atol 1e-7, as ONNX's "
        "backend runner). vprfilter's network takes one runtime input, so\n**every input after "
        "the first is bound as a constant**: the runner writes a copy of the model in\nwhich that "
        "input is an initializer holding the test's data (Conv's `W`, Reshape's `shape`, Add's\n"
        "`y`). Such a test checks the op with a constant operand, not with two runtime tensors.\n\n"
     << "Outcomes: *pass*; *fail* (the largest errors); *refused* (the importer's or engine's "
        "error\nmessage; `model.onnx` is the bound copy); *excluded* (not run, for a reason read "
        "from the model:\nan input or output that is not float32, no runtime input, ...). Each "
        "test runs in a process of\nits own, so a crash is a *fail* of that test.\n\n"
     << "One test: `onnx_conformance_runner " << in.data_dir
     << "/test_lrn`;\nthe gate alone: `onnx_conformance_runner --gate` "
        "(`--help` for the rest).\n\n"
     << "Ops: the claimed ops (`tests/conformance/claimed_ops.txt`, what the importer converts "
        "or folds)\nand the ops of issue 22's list (`tests/conformance/table_ops.txt`), so the "
        "table shows what is\nstill missing. A test belongs to the op it is named after (its "
        "graph's op; an `_expanded`\nvariant, the op's function body, to the op of the test it "
        "expands).\n\n"
     << "ctest `onnx_conformance` runs the " << gate.total()
     << " tests whose ops are all claimed\n(" << CountsText(gate)
     << ") and fails on a failure or on a refusal\nno known limit "
        "(`tests/conformance/known_limits.txt`, listed at the end) accounts for.\n\n";
  md << "| op | claimed | passed / total | failed | refused | excluded |\n"
     << "|---|---|---|---|---|---|\n";
  Counts total;
  for (const std::string& op : ops) {
    Counts c;
    for (const NodeTestInfo* test : by_op[op]) {
      c.Add(in.results.at(test->name).outcome);
      total.Add(in.results.at(test->name).outcome);
    }
    md << "| " << op << " | " << (in.claimed.count(op) ? "yes" : "") << " | " << c.pass << " / "
       << c.total() << " | " << c.fail << " | " << c.refused << " | " << c.excluded << " |\n";
  }
  md << "| **all** | | " << total.pass << " / " << total.total() << " | " << total.fail << " | "
     << total.refused << " | " << total.excluded << " |\n\n";
  std::vector<std::string> untested;
  for (const std::string& op : ops) {
    if (by_op[op].empty()) untested.push_back(op);
  }
  if (!untested.empty()) {
    md << "No node test in this data:";
    for (size_t i = 0; i < untested.size(); ++i) md << (i ? ", " : " ") << untested[i];
    md << ".\n\n";
  }
  // Tests with the same outcome and message share one line, in the order of their first test.
  md << "## Tests not passed\n";
  for (const std::string& op : ops) {
    std::vector<std::pair<std::string, std::vector<std::string>>> lines;
    for (const NodeTestInfo* test : by_op[op]) {
      const Result& r = in.results.at(test->name);
      if (r.outcome == Outcome::kPass) continue;
      const std::string line = std::string(OutcomeName(r.outcome)) +
                               (AcceptedBy(r, in.limits) ? " (known limit)" : "") + ": " + r.reason;
      auto it = std::find_if(lines.begin(), lines.end(), [&](auto& l) { return l.first == line; });
      if (it == lines.end()) it = lines.insert(lines.end(), {line, {}});
      it->second.push_back(test->name);
    }
    if (lines.empty()) continue;
    md << "\n### " << op << "\n\n";
    for (const auto& [line, names] : lines) {
      md << "-";
      for (size_t i = 0; i < names.size(); ++i) md << (i ? ", `" : " `") << names[i] << "`";
      md << " " << line << "\n";
    }
  }
  md << "\n## Known limits\n\nRefusals of claimed-op tests that ctest `onnx_conformance` "
        "accepts (a message containing\nthe fragment):\n\n";
  for (const KnownLimit& limit : in.limits)
    md << "- \"" << limit.fragment << "\": " << limit.why << "\n";
  return md.str();
}

}  // namespace vprfilter::conformance
