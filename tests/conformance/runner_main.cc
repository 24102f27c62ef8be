// onnx_conformance_runner: ONNX's backend node tests (libonnx-testdata) through vprfilter's ONNX
// importer and engine. See docs/onnx_conformance.md; --help for the modes.

#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include "conformance_report.h"
#include "node_test.h"
#include "vprfilter/core/error.h"

namespace fs = std::filesystem;
using namespace vprfilter::conformance;

namespace {

constexpr int kSkipped = 77;               // ctest's SKIP_RETURN_CODE
constexpr unsigned kTimeoutSeconds = 120;  // per test; node tests take milliseconds

const char kUsage[] =
    "usage: onnx_conformance_runner [options] [TEST_DIR...]\n"
    "  TEST_DIR...          run these node test folders, one line each\n"
    "  --gate               run every test whose ops are all claimed; exit 1 on a failure or\n"
    "                       on a refusal no known limit accounts for\n"
    "  --table FILE         write the markdown table (docs/onnx_conformance.md)\n"
    "  --check-table FILE   exit 1 when FILE differs from the table the runner would write\n"
    "  --data DIR           the node tests (default " VPRFILTER_NODE_TEST_DIR
    ")\n"
    "  --claimed FILE       claimed ops (default tests/conformance/claimed_ops.txt)\n"
    "  --table-ops FILE     further ops of the table (default tests/conformance/table_ops.txt)\n"
    "  --known-limits FILE  accepted refusals (default tests/conformance/known_limits.txt)\n"
    "  --no-fork            run the tests in this process (for a debugger)\n"
    "Inputs after a test's first are bound as constants (initializers of their test data).\n"
    "Exit status 77 (skipped) when the node test folder does not exist.\n";

struct Options {
  std::string data = VPRFILTER_NODE_TEST_DIR;
  std::string claimed = VPRFILTER_CONFORMANCE_DIR "/claimed_ops.txt";
  std::string table_ops = VPRFILTER_CONFORMANCE_DIR "/table_ops.txt";
  std::string known_limits = VPRFILTER_CONFORMANCE_DIR "/known_limits.txt";
  std::string table, check_table;
  bool gate = false, fork = true;
  std::vector<std::string> dirs;
};

Options ParseArgs(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) throw vprfilter::Error(arg + " expects a value");
      return argv[++i];
    };
    if (arg == "--help" || arg == "-h") {
      std::cout << kUsage;
      std::exit(0);
    } else if (arg == "--gate") {
      o.gate = true;
    } else if (arg == "--no-fork") {
      o.fork = false;
    } else if (arg == "--table") {
      o.table = value();
    } else if (arg == "--check-table") {
      o.check_table = value();
    } else if (arg == "--data") {
      o.data = value();
    } else if (arg == "--claimed") {
      o.claimed = value();
    } else if (arg == "--table-ops") {
      o.table_ops = value();
    } else if (arg == "--known-limits") {
      o.known_limits = value();
    } else if (arg.rfind("--", 0) == 0) {
      throw vprfilter::Error("unknown option " + arg + " (see --help)");
    } else {
      o.dirs.push_back(arg);
    }
  }
  if (!o.gate && o.table.empty() && o.check_table.empty() && o.dirs.empty()) {
    throw vprfilter::Error("nothing to do: give TEST_DIRs, --gate, --table or --check-table");
  }
  return o;
}

// Runs the test in a child process, so that a crash or a hang is that test's failure.
Result RunIsolated(const NodeTestInfo& test, const std::string& temp_dir) {
  int fds[2];
  if (pipe(fds) != 0) return {Outcome::kFail, "runner: pipe() failed"};
  std::cout.flush();
  const pid_t pid = fork();
  if (pid < 0) return {Outcome::kFail, "runner: fork() failed"};
  if (pid == 0) {
    close(fds[0]);
    alarm(kTimeoutSeconds);
    const Result r = RunNodeTest(test, temp_dir);
    // The outcome's digit, the bound inputs (one a line), an empty line, the reason.
    std::string message = std::to_string(static_cast<int>(r.outcome)) + "\n";
    for (const std::string& name : r.bound) message += name + "\n";
    message += "\n" + r.reason;
    for (size_t done = 0; done < message.size();) {
      const ssize_t n = write(fds[1], message.data() + done, message.size() - done);
      if (n <= 0) _exit(3);
      done += static_cast<size_t>(n);
    }
    _exit(0);
  }
  close(fds[1]);
  std::string message;
  char buffer[4096];
  for (ssize_t n; (n = read(fds[0], buffer, sizeof buffer)) > 0;) message.append(buffer, n);
  close(fds[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  if (WIFSIGNALED(status)) {
    const int signal = WTERMSIG(status);
    if (signal == SIGALRM) {
      return {Outcome::kFail, "timed out after " + std::to_string(kTimeoutSeconds) + " s"};
    }
    return {Outcome::kFail,
            "crashed: signal " + std::to_string(signal) + " (" + strsignal(signal) + ")"};
  }
  if (message.empty() || !WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    return {Outcome::kFail, "runner: the test process ended without a result"};
  }
  Result r(static_cast<Outcome>(message[0] - '0'));
  size_t at = 2;
  for (size_t end; (end = message.find('\n', at)) != std::string::npos && end > at; at = end + 1) {
    r.bound.push_back(message.substr(at, end - at));
  }
  r.reason = message.substr(std::min(message.size(), at + 1));
  return r;
}

// ": line N is 'old', the runner writes 'new'" for the first line that differs.
std::string FirstDifference(const std::string& file, const std::string& written) {
  std::istringstream a(file), b(written);
  std::string x, y;
  for (int line = 1;; ++line) {
    const bool more_a = static_cast<bool>(std::getline(a, x));
    const bool more_b = static_cast<bool>(std::getline(b, y));
    if (!more_a && !more_b) return "";
    if (!more_a) x = "(end of file)";
    if (!more_b) y = "(end of file)";
    if (!more_a || !more_b || x != y) {
      return ": line " + std::to_string(line) + " is\n  " + x + "\nwhere the runner writes\n  " + y;
    }
  }
}

int Main(const Options& o) {
  const fs::path temp = fs::temp_directory_path() / "vprfilter_conformance_XXXXXX";
  std::string temp_dir = temp.string();
  if (mkdtemp(temp_dir.data()) == nullptr) {
    throw vprfilter::Error(temp.parent_path().string() + ": cannot create a temporary folder");
  }
  struct Cleanup {
    std::string dir;
    ~Cleanup() {
      std::error_code ignored;
      fs::remove_all(dir, ignored);
    }
  } cleanup{temp_dir};
  auto run = [&](const NodeTestInfo& test) {
    return o.fork ? RunIsolated(test, temp_dir) : RunNodeTest(test, temp_dir);
  };

  int status = 0;
  for (const std::string& dir : o.dirs) {
    const NodeTestInfo test = ReadNodeTestInfo(dir);
    const Result r = run(test);
    std::cout << OutcomeName(r.outcome) << " " << test.name
              << (r.reason.empty() ? "" : ": " + r.reason) << BoundText(r) << "\n";
    if (r.outcome == Outcome::kFail) status = 1;
  }
  if (!o.gate && o.table.empty() && o.check_table.empty()) return status;

  if (!fs::is_directory(o.data)) {
    std::cout << "SKIPPED: " << o.data
              << " does not exist; install Debian's libonnx-testdata (scripts/setup.sh)\n";
    return kSkipped;
  }
  TableInputs in;
  in.data_dir = o.data;
  in.tests = ListNodeTests(o.data);
  in.claimed = ReadOpList(o.claimed);
  in.table_ops = ReadOpList(o.table_ops);
  in.limits = ReadKnownLimits(o.known_limits);
  const bool table = !o.table.empty() || !o.check_table.empty();
  for (const NodeTestInfo& test : in.tests) {
    if (AllOpsClaimed(test, in.claimed) || (table && InTable(test, in))) {
      in.results[test.name] = run(test);
    }
  }
  if (o.gate && !Gate(in.tests, in.results, in.claimed, in.limits, std::cout)) status = 1;
  const std::string markdown = table ? ConformanceTable(in) : "";
  if (!o.table.empty()) {
    std::ofstream file(o.table, std::ios::binary | std::ios::trunc);
    if (!(file << markdown) || !file.flush()) throw vprfilter::Error(o.table + ": cannot write");
    std::cout << "wrote " << o.table << " (" << in.results.size() << " tests run)\n";
  }
  if (!o.check_table.empty()) {
    std::ifstream file(o.check_table, std::ios::binary);
    std::stringstream text;
    text << file.rdbuf();
    if (!file || text.str() != markdown) {
      std::cout << o.check_table << " is not what the runner writes now"
                << FirstDifference(text.str(), markdown) << "\nregenerate it with\n"
                << "  onnx_conformance_runner --table " << o.check_table
                << "\n(build/tests/conformance/) and review the difference.\n";
      status = 1;
    } else {
      std::cout << o.check_table << " is up to date (" << in.results.size() << " tests run)\n";
    }
  }
  return status;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return Main(ParseArgs(argc, argv));
  } catch (const std::exception& e) {
    std::cerr << "onnx_conformance_runner: " << e.what() << "\n";
    return 2;
  }
}
