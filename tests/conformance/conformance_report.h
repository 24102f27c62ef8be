#pragma once

// What the conformance runner concludes from the results of many node tests: the ctest gate over
// the claimed ops and the markdown table of docs/onnx_conformance.md.

#include <map>
#include <ostream>
#include <set>
#include <string>
#include <vector>

#include "node_test.h"

namespace vprfilter::conformance {

// An op list file: one op per line; '#' starts a comment; blank lines are skipped. Error naming
// the file for a missing file or a duplicate op.
std::set<std::string> ReadOpList(const std::string& path);

// A refusal the gate accepts: its message contains `fragment`, a limit vprfilter states (why).
struct KnownLimit {
  std::string fragment;
  std::string why;
};
// Lines "fragment | why"; '#' comments and blank lines skipped. Error naming the file and line.
std::vector<KnownLimit> ReadKnownLimits(const std::string& path);

// The tests the gate runs: those whose ops are all claimed.
bool AllOpsClaimed(const NodeTestInfo& test, const std::set<std::string>& claimed);

using Results = std::map<std::string, Result>;  // by test name

// The limit a refusal falls under, or nullptr.
const KnownLimit* AcceptedBy(const Result& result, const std::vector<KnownLimit>& limits);

// Prints each claimed-op test and a summary per op to `out`; returns false when a test failed,
// was refused with no known limit matching its message, or a known limit matched no test.
bool Gate(const std::vector<NodeTestInfo>& tests, const Results& results,
          const std::set<std::string>& claimed, const std::vector<KnownLimit>& limits,
          std::ostream& out);

struct TableInputs {
  std::vector<NodeTestInfo> tests;  // every node test (as ListNodeTests)
  Results results;                  // of the tests the table and the gate cover
  std::set<std::string> claimed, table_ops;
  std::vector<KnownLimit> limits;
  std::string data_dir;
};
// The tests the table covers: those of a claimed op or of a table op.
bool InTable(const NodeTestInfo& test, const TableInputs& in);
// docs/onnx_conformance.md.
std::string ConformanceTable(const TableInputs& in);

}  // namespace vprfilter::conformance
