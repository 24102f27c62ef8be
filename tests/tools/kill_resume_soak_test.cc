// Kill-and-resume soak of the `vprfilter` executable, and Ctrl-C as a clean stop.
//
// CliKillResumeSoak: `calibrate` (aggregate vote and joint), `describe` and `build-database` are
// killed with SIGKILL at seeded random moments: after a random delay, as soon as a temporary file
// appears in the output folder (a file being written), or just after a file was renamed into place.
// After every kill each output that exists must be complete (the filter, the checkpoint, the
// plots, the .npy, the database and the descriptor cache's entries parse with the library's readers
// and hold what the uninterrupted run wrote); the only other files allowed are temporaries of the
// killed writers. `calibrate` is resumed after every kill and must end with the uninterrupted
// run's filter (timings aside). A run may end before its random moment comes: it is then checked
// as complete, so no outcome depends on the machine's speed; and so that the number of runs does
// not either, the first `calibrate` run and every one after a run that was not killed are held
// right after their first checkpoint (VPRFILTER_TEST_HOLD_AFTER_CHECKPOINT, tools/vprfilter/
// test_hold.h) and killed there: at least every other run is a kill.
// VPRFILTER_SOAK_SEED reproduces a run's sequence of kill moments (the moments themselves depend
// on the machine's speed); VPRFILTER_SOAK_KILLS scales the number of kills (calibrate) and of
// runs (describe and build-database).
//
// CliInterrupt: SIGINT stops `calibrate` (vote) and `experiment`, and SIGTERM `calibrate` (joint),
// after a complete checkpoint, with exit status 128 + the signal and the command that continues
// it; that command finishes with the uninterrupted run's filter. A second SIGINT kills at once.
// Each run is held after its first checkpoint while it is signalled, so it cannot finish first.

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/inotify.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "test_support.h"
#include "vprfilter/calibration/calibrated_filter.h"
#include "vprfilter/core/json_file.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/facade/calibrate.h"
#include "vprfilter/facade/place_database.h"
#include "vprfilter/filtering/feature_map_filter.h"

namespace vprfilter {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using ::testing::HasSubstr;
using Clock = std::chrono::steady_clock;

// 24 channels at F = relu1; with --batch-size 1 a set is 12 greedy iterations.
constexpr const char* kPrototxt = R"(name: "soak"
input: "data"
input_dim: 1
input_dim: 3
input_dim: 35
input_dim: 35
layer { name: "conv1" type: "Convolution" bottom: "data" top: "conv1"
        convolution_param { num_output: 24 kernel_size: 3 } }
layer { name: "relu1" type: "ReLU" bottom: "conv1" top: "conv1" }
layer { name: "pool1" type: "Pooling" bottom: "conv1" top: "pool1"
        pooling_param { pool: MAX kernel_size: 3 stride: 2 } }
layer { name: "conv2" type: "Convolution" bottom: "pool1" top: "conv2"
        convolution_param { num_output: 16 kernel_size: 3 pad: 1 } }
layer { name: "relu2" type: "ReLU" bottom: "conv2" top: "conv2" }
)";

uint64_t SoakSeed() {
  const char* text = std::getenv("VPRFILTER_SOAK_SEED");
  return text != nullptr ? std::strtoull(text, nullptr, 10) : 20261217;
}

int Kills(int default_kills) {
  const char* text = std::getenv("VPRFILTER_SOAK_KILLS");
  return text != nullptr ? std::max(1, std::atoi(text)) : default_kills;
}

std::string ReadText(const fs::path& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

constexpr const char* kHoldVariable = "VPRFILTER_TEST_HOLD_AFTER_CHECKPOINT";

// One run of the executable, its stdout and stderr in `log`; with `hold`, held after its first
// checkpoint until `hold` is removed (tools/vprfilter/test_hold.h).
class Child {
 public:
  Child(const std::vector<std::string>& args, const fs::path& log, const fs::path& hold = {}) {
    std::vector<std::string> words{VPRFILTER_CLI};
    words.insert(words.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (std::string& w : words) argv.push_back(w.data());
    argv.push_back(nullptr);
    // The environment is built before fork: the child only calls async-signal-safe functions.
    std::vector<std::string> variables;
    const std::string prefix = std::string(kHoldVariable) + "=";
    for (char** e = environ; *e != nullptr; ++e) {
      if (std::string(*e).rfind(prefix, 0) != 0) variables.emplace_back(*e);
    }
    if (!hold.empty()) variables.push_back(prefix + hold.string());
    std::vector<char*> envp;
    for (std::string& v : variables) envp.push_back(v.data());
    envp.push_back(nullptr);
    const std::string log_path = log.string();
    pid_ = ::fork();
    if (pid_ == 0) {
      const int fd = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      if (fd >= 0) {
        ::dup2(fd, 1);
        ::dup2(fd, 2);
      }
      ::execve(argv[0], argv.data(), envp.data());
      ::_exit(127);
    }
    EXPECT_GT(pid_, 0) << "fork failed";
  }
  ~Child() {
    if (running()) {
      ::kill(pid_, SIGKILL);
      Wait();
    }
  }
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;

  // True while it runs (reaps it when it ended).
  bool running() {
    if (!status_) {
      int status = 0;
      if (::waitpid(pid_, &status, WNOHANG) == pid_) status_ = status;
    }
    return !status_;
  }
  int Wait() {
    if (!status_) {
      int status = 0;
      ::waitpid(pid_, &status, 0);
      status_ = status;
    }
    return *status_;
  }
  void Signal(int signal) const { ::kill(pid_, signal); }
  pid_t pid() const { return pid_; }
  // Sleeps up to `time`, returning early when the child ended; true if it still runs.
  bool SleepWhileRunning(std::chrono::microseconds time) {
    const auto end = Clock::now() + time;
    while (running()) {
      const auto now = Clock::now();
      if (now >= end) return true;
      std::this_thread::sleep_for(
          std::min<Clock::duration>(end - now, std::chrono::microseconds(200)));
    }
    return false;
  }

 private:
  pid_t pid_ = -1;
  std::optional<int> status_;
};

// Events in one folder: files created, written and renamed into place.
class FolderWatch {
 public:
  explicit FolderWatch(const fs::path& dir) {
    fd_ = ::inotify_init1(IN_NONBLOCK | IN_CLOEXEC);
    EXPECT_GE(fd_, 0);
    EXPECT_GE(::inotify_add_watch(fd_, dir.c_str(), IN_CREATE | IN_MODIFY | IN_MOVED_TO), 0);
  }
  ~FolderWatch() { ::close(fd_); }
  FolderWatch(const FolderWatch&) = delete;
  FolderWatch& operator=(const FolderWatch&) = delete;

  // Waits up to 2 ms for events; true if one of `mask` happened.
  bool Wait(uint32_t mask) {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, 2) <= 0) return false;
    alignas(inotify_event) char buffer[8192];
    const ssize_t n = ::read(fd_, buffer, sizeof(buffer));
    bool hit = false;
    for (ssize_t i = 0; i < n;) {
      const auto* e = reinterpret_cast<const inotify_event*>(buffer + i);
      hit = hit || (e->mask & mask) != 0;
      i += static_cast<ssize_t>(sizeof(inotify_event) + e->len);
    }
    return hit;
  }

 private:
  int fd_ = -1;
};

// kHeld: held after the run's first checkpoint (calibrate only) and killed there, always;
// kNever: run to the end.
enum class KillMode { kDelay, kDuringWrite, kAfterRename, kHeld, kNever };

struct KillPlan {
  KillMode mode;
  std::chrono::microseconds delay;  // kDelay: after the start; otherwise after the event
  int skip_events;                  // events let pass before the one that kills
};

KillPlan DrawPlan(std::mt19937_64& rng, std::chrono::microseconds run_time) {
  const int mode = std::uniform_int_distribution<int>(0, 2)(rng);
  KillPlan plan{static_cast<KillMode>(mode), {}, std::uniform_int_distribution<int>(0, 6)(rng)};
  if (plan.mode == KillMode::kDelay) {
    plan.delay = std::chrono::microseconds(std::uniform_int_distribution<int64_t>(
        0, static_cast<int64_t>(run_time.count() * 1.2))(rng));
  } else if (plan.mode == KillMode::kAfterRename) {
    plan.delay = std::chrono::microseconds(std::uniform_int_distribution<int>(0, 3000)(rng));
  }
  return plan;
}

const char* ToString(KillMode mode) {
  switch (mode) {
    case KillMode::kDelay:
      return "delay";
    case KillMode::kDuringWrite:
      return "during-write";
    case KillMode::kAfterRename:
      return "after-rename";
    case KillMode::kHeld:
      return "held";
    case KillMode::kNever:
      return "never";
  }
  return "?";
}

// Waits until `path` exists; false if the child ended first. (A hang is ended by ctest's
// timeout.)
bool WaitForFile(Child& child, const fs::path& path) {
  while (!fs::exists(path)) {
    if (!child.running()) return false;
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  }
  return true;
}

// Runs the command and kills it by the plan; true if it was killed (false: it ended first).
// kHeld uses `hold` (outside `watched`) as the hold file.
bool RunAndKill(const std::vector<std::string>& args, const fs::path& watched, const fs::path& log,
                const KillPlan& plan, const fs::path& hold = {}) {
  FolderWatch watch(watched);
  const bool held = plan.mode == KillMode::kHeld;
  Child child(args, log, held ? hold : fs::path());
  bool live = true;
  if (held) {
    live = WaitForFile(child, hold);
  } else if (plan.mode == KillMode::kNever) {
    child.Wait();
    live = false;
  } else if (plan.mode == KillMode::kDelay) {
    live = child.SleepWhileRunning(plan.delay);
  } else {
    // A file created (an atomic writer's temporary) or changed (written, or truncated by a writer
    // that overwrites in place, which this catches).
    const uint32_t mask = plan.mode == KillMode::kDuringWrite ? IN_CREATE | IN_MODIFY : IN_MOVED_TO;
    int seen = 0;
    while ((live = child.running())) {
      if (watch.Wait(mask) && seen++ == plan.skip_events) break;
    }
    if (live && plan.delay.count() > 0) live = child.SleepWhileRunning(plan.delay);
  }
  if (live) child.Signal(SIGKILL);
  const int status = child.Wait();
  if (held) fs::remove(hold);
  if (WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) return true;
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0)
      << "status " << status << " (kill " << ToString(plan.mode) << "):\n"
      << ReadText(log);
  return false;
}

// Everything but wall times.
json WithoutTimings(json doc) {
  doc.erase("timings");
  if (doc.contains("sets")) {
    for (auto& set : doc["sets"]) {
      set.erase("seconds");
      set.erase("validation_seconds");
    }
  }
  if (doc.contains("joint")) doc["joint"].erase("seconds");
  return doc;
}

bool IsTemporary(const std::string& name) { return name.find(".tmp-") != std::string::npos; }

// The files of `dir` other than the killed writers' temporaries (which must be temporaries of one
// of `outputs`).
std::vector<std::string> OutputsIn(const fs::path& dir, const std::vector<std::string>& outputs) {
  std::vector<std::string> found;
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    if (IsTemporary(name)) {
      bool known = false;
      for (const std::string& o : outputs) known = known || name.rfind(o + ".tmp-", 0) == 0;
      EXPECT_TRUE(known) << "temporary of an unknown output: " << name;
      continue;
    }
    EXPECT_NE(std::find(outputs.begin(), outputs.end(), name), outputs.end())
        << "unexpected file " << name;
    found.push_back(name);
  }
  return found;
}

class CliKillResumeSoak : public ::testing::Test {
 protected:
  void SetUp() override {
    // The CLI would otherwise start itself again to set it (main.cc): a shorter start.
    ::setenv("OMP_WAIT_POLICY", "PASSIVE", 0);
    const testing::TinyModelFiles files = testing::WriteRandomCaffeModel(tmp_.path(), kPrototxt, 9);
    model_ = {"--model", files.prototxt, "--weights", files.weights};
    traverse_ = testing::WriteNoisyTraverse(tmp_.path(), 40);
    seed_ = SoakSeed();
    std::cout << "VPRFILTER_SOAK_SEED=" << seed_ << "\n";
  }
  std::vector<std::string> Calibrate(const fs::path& out, const std::vector<std::string>& extra) {
    std::vector<std::string> args{"calibrate"};
    args.insert(args.end(), model_.begin(), model_.end());
    for (const std::string& a : std::vector<std::string>{
             "--filter-layer", "relu1", "--extract-layer", "relu2", "--query",
             (tmp_ / "query").string(), "--reference", (tmp_ / "reference").string(), "--calib",
             "2:3:32", "--hard-offset", "4", "--negatives", "2", "--batch-size", "1", "--quiet",
             "--out", out.string()}) {
      args.push_back(a);
    }
    args.insert(args.end(), extra.begin(), extra.end());
    return args;
  }
  // The uninterrupted run: its filter JSON and its wall time.
  json Reference(const std::vector<std::string>& extra, std::chrono::microseconds& time) {
    const fs::path dir = tmp_ / "reference_run";
    fs::create_directories(dir);
    const auto start = Clock::now();
    Child child(Calibrate(dir / "filter.json", extra), dir / "log.txt");
    const int status = child.Wait();
    time = std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - start);
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << ReadText(dir / "log.txt");
    json doc = ReadJsonObject((dir / "filter.json").string(), "filter");
    fs::remove_all(dir);
    return doc;
  }

  // Kills `calibrate --resume` `kills` times, checking the folder after each kill, and resumes
  // until it completes; returns the completed cycles (a run that completed is started again
  // from nothing until the kills are done).
  void Soak(const std::vector<std::string>& extra, int kills, bool joint) {
    std::chrono::microseconds time{};
    const json reference = Reference(extra, time);
    std::cout << "uninterrupted run: " << time.count() / 1000 << " ms\n";
    const json expected = WithoutTimings(reference);
    const fs::path dir = tmp_ / (joint ? "soak_joint" : "soak_vote");
    fs::create_directories(dir);
    const fs::path log = dir.string() + ".log";  // outside the watched folder
    const std::string out = "filter.json", checkpoint = "filter.json.checkpoint.json";
    std::vector<std::string> args = Calibrate(dir / out, extra);
    args.push_back("--resume");
    // The plots, written after the filter: each that exists decodes (not recorded in the filter).
    const fs::path plots = dir.string() + "_plots";
    if (!joint) {
      args.push_back("--plots");
      args.push_back(plots.string());
    }
    std::mt19937_64 rng(seed_ + (joint ? 1 : 0));
    int killed = 0, runs = 0, completed = 0, during_write = 0, checkpoints_seen = 0, plots_seen = 0;
    size_t most_done = 0;
    // A run that was not killed completed the calibration, so the next starts from nothing and
    // reaches a first checkpoint: held there, it is killed (and leaves a checkpoint to check).
    bool hold_next = true;
    for (;;) {
      const bool last = killed >= kills;
      KillPlan plan = DrawPlan(rng, time);
      if (hold_next) plan.mode = KillMode::kHeld;
      if (last) plan = {KillMode::kNever, {}, 0};  // to the end
      const bool was_killed = RunAndKill(args, dir, log, plan, tmp_ / "held");
      EXPECT_TRUE(was_killed || plan.mode != KillMode::kHeld) << "a held run finished";
      hold_next = !was_killed;
      ++runs;
      killed += was_killed;
      const std::vector<std::string> files = OutputsIn(dir, {out, checkpoint});
      const bool has_out = std::count(files.begin(), files.end(), out) > 0;
      const bool has_checkpoint = std::count(files.begin(), files.end(), checkpoint) > 0;
      bool has_temporary = false;
      for (const auto& e : fs::directory_iterator(dir)) {
        has_temporary = has_temporary || IsTemporary(e.path().filename().string());
      }
      during_write += was_killed && has_temporary && plan.mode == KillMode::kDuringWrite;
      if (has_out) {
        // Complete and the uninterrupted run's (the filter is written before the checkpoint is
        // removed, so a kill in between leaves both).
        const json doc = ReadJsonObject((dir / out).string(), "filter");
        EXPECT_EQ(WithoutTimings(doc), expected) << "run " << runs;
        EXPECT_NO_THROW(ReadFeatureMapFilter((dir / out).string()));
      }
      if (fs::exists(plots)) {
        for (const auto& e : fs::directory_iterator(plots)) {
          const std::string name = e.path().filename().string();
          if (IsTemporary(name)) continue;
          EXPECT_FALSE(cv::imread(e.path().string()).empty()) << "run " << runs << ": " << name;
          ++plots_seen;
        }
      }
      if (has_checkpoint) {
        ++checkpoints_seen;
        const json doc = ReadJsonObject((dir / checkpoint).string(), "checkpoint");
        EXPECT_EQ(doc.value("format", ""), "vprfilter-calibration-checkpoint-1");
        const std::vector<SetResult> sets = SetResultsFromJson(doc.at("sets"), "checkpoint");
        if (!joint) {
          // The finished sets, each as the uninterrupted run found it.
          ASSERT_LE(sets.size(), expected["sets"].size());
          for (size_t i = 0; i < sets.size(); ++i) {
            json set = doc["sets"][i];
            set.erase("seconds");
            EXPECT_EQ(set, expected["sets"][i]) << "run " << runs << ", set " << i;
          }
          EXPECT_GE(sets.size(), most_done) << "a checkpoint went back";
          most_done = std::max(most_done, sets.size());
        } else {
          // The joint search so far: a prefix of the uninterrupted run's curve.
          ASSERT_TRUE(doc.contains("joint"));
          const json& curve = doc["joint"]["curve"];
          const json& full = expected["joint"]["curve"];
          ASSERT_LE(curve.size(), full.size());
          for (size_t k = 0; k < curve.size(); ++k) {
            EXPECT_EQ(curve[k], full[k]) << "run " << runs << ", iteration " << k;
          }
          EXPECT_GE(curve.size(), most_done) << "a checkpoint went back";
          most_done = std::max(most_done, curve.size());
        }
      }
      if (has_out && !has_checkpoint) {  // complete
        ++completed;
        most_done = 0;
        if (last) break;
        fs::remove(dir / out);  // again from nothing, until the kills are done
      }
      // At least every other run is a kill (hold_next).
      ASSERT_LE(runs, 2 * kills + 2) << "calibrate does not complete";
    }
    std::cout << killed << " kills (" << during_write << " left a temporary) in " << runs
              << " runs, " << completed << " completed calibrations, checkpoint present after "
              << checkpoints_seen << " runs, " << plots_seen << " plots checked\n";
    EXPECT_GE(killed, kills);
    EXPECT_GE(checkpoints_seen, 1);
  }

  testing::TempDir tmp_;
  std::vector<std::string> model_;
  testing::TraverseFiles traverse_;
  uint64_t seed_ = 0;
};

TEST_F(CliKillResumeSoak, CalibrateVote) { Soak({}, Kills(24), false); }

// A checkpoint after every iteration: many more writes to kill.
TEST_F(CliKillResumeSoak, CalibrateJoint) { Soak({"--aggregate", "joint"}, Kills(16), true); }

// Killed describe and build-database runs leave their output complete or absent; the descriptor
// cache they fill stays valid (the last run reads it and must give the uninterrupted output).
TEST_F(CliKillResumeSoak, DescribeAndBuildDatabase) {
  const fs::path dir = tmp_ / "out", cache = tmp_ / "cache";
  fs::create_directories(dir);
  std::vector<std::string> describer = model_;
  for (const char* a : {"--layer", "relu2", "--batch", "4", "--quiet", "--images"}) {
    describer.push_back(a);
  }
  describer.push_back((tmp_ / "reference").string());
  auto describe = [&](const fs::path& out, const fs::path& cache_dir) {
    std::vector<std::string> args{"describe"};
    args.insert(args.end(), describer.begin(), describer.end());
    for (const std::string& a :
         std::vector<std::string>{"--cache-dir", cache_dir.string(), "--out", out.string()}) {
      args.push_back(a);
    }
    return args;
  };
  auto build = [&](const fs::path& out, const fs::path& cache_dir) {
    std::vector<std::string> args = describe(out, cache_dir);
    args[0] = "build-database";
    return args;
  };
  // The uninterrupted outputs, without a cache.
  const fs::path expected_npy = tmp_ / "expected.npy", expected_db = tmp_ / "expected.vpr";
  const auto start = Clock::now();
  ASSERT_EQ(Child(describe(expected_npy, tmp_ / "cache0"), tmp_ / "log0.txt").Wait(), 0)
      << ReadText(tmp_ / "log0.txt");
  const auto time = std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - start);
  ASSERT_EQ(Child(build(expected_db, tmp_ / "cache1"), tmp_ / "log1.txt").Wait(), 0)
      << ReadText(tmp_ / "log1.txt");
  const Tensor expected = ReadNpy(expected_npy.string());
  const PlaceDatabase expected_database = PlaceDatabase::Load(expected_db.string());

  auto check_npy = [&](const fs::path& path) {
    const Tensor t = ReadNpy(path.string());
    ASSERT_EQ(t.shape(), expected.shape());
    EXPECT_EQ(std::memcmp(t.data(), expected.data(), sizeof(float) * expected.size()), 0);
  };
  auto check_db = [&](const fs::path& path) {
    const PlaceDatabase db = PlaceDatabase::Load(path.string());
    ASSERT_EQ(db.size(), expected_database.size());
    ASSERT_EQ(db.dim(), expected_database.dim());
    EXPECT_EQ(db.names(), expected_database.names());
    EXPECT_EQ(std::memcmp(db.descriptors(), expected_database.descriptors(),
                          sizeof(float) * db.size() * db.dim()),
              0);
  };
  // Every cache entry that exists is complete (a truncated one would be read by the next run).
  auto check_cache = [&] {
    if (!fs::exists(cache)) return;
    for (const auto& entry : fs::recursive_directory_iterator(cache)) {
      const std::string name = entry.path().filename().string();
      if (!entry.is_regular_file() || IsTemporary(name) || entry.path().extension() != ".npy") {
        continue;
      }
      const Tensor row = ReadNpy(entry.path().string());
      EXPECT_EQ(row.size(), expected.dim(1)) << entry.path();
    }
  };

  // A fixed number of runs, so that no outcome depends on how many of them end before their kill.
  std::mt19937_64 rng(seed_ + 2);
  const int runs_wanted = 2 * Kills(20);
  int killed = 0, runs = 0;
  for (int i = 0; i < runs_wanted; ++i) {
    const bool db = i % 2 == 1;
    // Every fourth pair of runs starts without a cache, so that describing itself is killed.
    if (i % 8 == 0) fs::remove_all(cache);
    KillPlan plan = DrawPlan(rng, time);
    plan.skip_events = 0;  // the output is the only file written in `dir`
    const std::string name = db ? "places.vpr" : "descriptors.npy";
    fs::remove(dir / name);
    const bool was_killed = RunAndKill(db ? build(dir / name, cache) : describe(dir / name, cache),
                                       dir, tmp_ / "log.txt", plan);
    ++runs;
    killed += was_killed;
    const std::vector<std::string> files = OutputsIn(dir, {"places.vpr", "descriptors.npy"});
    if (std::count(files.begin(), files.end(), name) > 0) {
      if (db) {
        check_db(dir / name);
      } else {
        check_npy(dir / name);
      }
    } else {
      EXPECT_TRUE(was_killed) << "a completed run left no " << name;
    }
    check_cache();
  }
  std::cout << killed << " kills in " << runs << " runs\n";
  // Whatever the kills left in the cache gives the uninterrupted outputs.
  ASSERT_EQ(Child(describe(dir / "final.npy", cache), tmp_ / "log.txt").Wait(), 0)
      << ReadText(tmp_ / "log.txt");
  check_npy(dir / "final.npy");
  ASSERT_EQ(Child(build(dir / "final.vpr", cache), tmp_ / "log.txt").Wait(), 0)
      << ReadText(tmp_ / "log.txt");
  check_db(dir / "final.vpr");
}

using CliInterrupt = CliKillResumeSoak;

// Whether the process catches `signal`: false once its handler ran (it restores the default
// action, SA_RESETHAND).
bool CatchesSignal(pid_t pid, int signal) {
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(status, line);) {
    if (line.rfind("SigCgt:", 0) == 0) {
      return (std::stoull(line.substr(7), nullptr, 16) & (1ull << (signal - 1))) != 0;
    }
  }
  return false;
}

// Sends `signal` to the child and waits until its handler ran (or the child ended).
void SignalAndWaitUntilHandled(Child& child, int signal) {
  EXPECT_TRUE(CatchesSignal(child.pid(), signal));
  child.Signal(signal);
  while (child.running() && CatchesSignal(child.pid(), signal)) {
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  }
}

// Sends `signal` to a child held at `hold` and lets it go on once the signal was handled: the
// run then stops at its next stop check, with the checkpoint it was held after.
void SignalHeld(Child& child, const fs::path& hold, int signal) {
  SignalAndWaitUntilHandled(child, signal);
  fs::remove(hold);
}

// The command the message says continues the run: the line after "continue with".
std::string ContinueCommand(const std::string& message) {
  const std::string marker = "continue with\n  ";
  const size_t at = message.find(marker);
  if (at == std::string::npos) return "";
  const size_t begin = at + marker.size();
  return message.substr(begin, message.find('\n', begin) - begin);
}

TEST_F(CliInterrupt, CalibrateStopsAfterACompleteCheckpointAndSaysHowToContinue) {
  std::chrono::microseconds time{};
  const json expected = WithoutTimings(Reference({}, time));
  const fs::path dir = tmp_ / "interrupted", log = tmp_ / "interrupted.log";
  fs::create_directories(dir);
  const fs::path out = dir / "filter.json", checkpoint = dir / "filter.json.checkpoint.json";
  // Held after the first set: the handler is installed and the checkpoint holds set 1.
  const fs::path hold = tmp_ / "held";
  Child child(Calibrate(out, {}), log, hold);
  ASSERT_TRUE(WaitForFile(child, hold)) << ReadText(log);
  SignalHeld(child, hold, SIGINT);
  const int status = child.Wait();
  const std::string message = ReadText(log);
  ASSERT_TRUE(WIFEXITED(status)) << "status " << status << ": " << message;
  EXPECT_EQ(WEXITSTATUS(status), 130) << message;
  std::cout << message;
  EXPECT_THAT(message, HasSubstr("interrupted (SIGINT): calibration stopped"));
  EXPECT_THAT(message, HasSubstr("the checkpoint " + checkpoint.string() + " holds "));
  EXPECT_THAT(message, ::testing::Not(HasSubstr("error:")));
  // The checkpoint is complete, its sets those of the uninterrupted run; no filter, no temporary.
  EXPECT_FALSE(fs::exists(out));
  const json doc = ReadJsonObject(checkpoint.string(), "checkpoint");
  const std::vector<SetResult> sets = SetResultsFromJson(doc.at("sets"), "checkpoint");
  // Stopped before set 2 (10 sets were left).
  ASSERT_EQ(sets.size(), 1u);
  EXPECT_THAT(message, HasSubstr(std::to_string(sets.size()) + " of " +
                                 std::to_string(expected["sets"].size()) + " sets"));
  for (size_t i = 0; i < sets.size(); ++i) {
    json set = doc["sets"][i];
    set.erase("seconds");
    EXPECT_EQ(set, expected["sets"][i]) << "set " << i;
  }
  for (const auto& e : fs::directory_iterator(dir)) {
    EXPECT_FALSE(IsTemporary(e.path().filename().string())) << e.path();
  }
  // The command it names is this one with --resume, and it finishes the run.
  const std::string command = ContinueCommand(message);
  EXPECT_THAT(command, HasSubstr(" --resume"));
  EXPECT_THAT(command, HasSubstr("--out " + out.string()));
  const testing::CommandResult resumed = testing::RunCommand(command);
  ASSERT_EQ(resumed.exit_code, 0) << command << "\n" << resumed.output;
  EXPECT_EQ(WithoutTimings(ReadJsonObject(out.string(), "filter")), expected);
  EXPECT_FALSE(fs::exists(checkpoint));
}

// Aggregate joint stops after an iteration's checkpoint; resuming gives the same filter. SIGTERM
// here (what `kill` and service managers send) stops as SIGINT does, with status 128 + 15.
TEST_F(CliInterrupt, JointCalibrateStopsOnSigtermAfterAnIterationsCheckpoint) {
  std::chrono::microseconds time{};
  const json expected = WithoutTimings(Reference({"--aggregate", "joint"}, time));
  const fs::path dir = tmp_ / "interrupted", log = tmp_ / "interrupted.log";
  fs::create_directories(dir);
  const fs::path out = dir / "filter.json", checkpoint = dir / "filter.json.checkpoint.json";
  const fs::path hold = tmp_ / "held";
  Child child(Calibrate(out, {"--aggregate", "joint"}), log, hold);
  ASSERT_TRUE(WaitForFile(child, hold)) << ReadText(log);
  SignalHeld(child, hold, SIGTERM);
  const int status = child.Wait();
  const std::string message = ReadText(log);
  ASSERT_TRUE(WIFEXITED(status)) << "status " << status << ": " << message;
  EXPECT_EQ(WEXITSTATUS(status), 143) << message;
  EXPECT_THAT(message, HasSubstr("interrupted (SIGTERM): calibration stopped"));
  EXPECT_THAT(message, HasSubstr("iterations; continue with"));
  const json doc = ReadJsonObject(checkpoint.string(), "checkpoint");
  // Held after iteration 1's checkpoint, stopped right after it (of 12).
  ASSERT_EQ(doc["joint"]["curve"].size(), 1u);
  ASSERT_LT(doc["joint"]["curve"].size(), expected["joint"]["curve"].size());
  const testing::CommandResult resumed = testing::RunCommand(ContinueCommand(message));
  ASSERT_EQ(resumed.exit_code, 0) << message << "\n" << resumed.output;
  EXPECT_EQ(WithoutTimings(ReadJsonObject(out.string(), "filter")), expected);
}

// The library's hook without signals: CalibrateFilter asks should_stop before every set and after
// every iteration but a set's (joint: the search's) last, so counting the asks stops it at a known
// point.
class CalibrationStop : public CliKillResumeSoak {
 protected:
  CalibrateOptions Options(const fs::path& out) const {
    CalibrateOptions o;
    o.model.model = model_[1];
    o.model.weights = model_[3];
    o.query_dir = (tmp_ / "query").string();
    o.reference_dir = (tmp_ / "reference").string();
    o.search.filter_layer = "relu1";
    o.search.extract_layer = "relu2";
    o.search.batch_size = 1;
    o.calib = "2:3:32";  // 11 sets of 12 iterations
    o.sets.hard_offset = 4;
    o.sets.random_negatives = 2;
    o.out = out.string();
    return o;
  }
};

TEST_F(CalibrationStop, VoteStopsInASetAndResumesToTheSameFilter) {
  ASSERT_TRUE(CalibrateFilter(Options(tmp_ / "whole.json")).complete);
  const json expected = WithoutTimings(ReadJsonObject((tmp_ / "whole.json").string(), "filter"));
  CalibrateOptions o = Options(tmp_ / "stopped.json");
  int asks = 0;
  // Asks 1-12: set 1 (before it, then after its iterations 1-11); 25-36: set 3.
  o.should_stop = [&asks] { return ++asks == 30; };
  try {
    CalibrateFilter(o);
    FAIL() << "not stopped";
  } catch (const CalibrationStopped& e) {
    EXPECT_EQ(asks, 30);
    EXPECT_FALSE(e.joint());
    EXPECT_EQ(e.done(), 2u);
    EXPECT_EQ(e.total(), 11u);
    EXPECT_EQ(e.checkpoint_path(), o.out + ".checkpoint.json");
    EXPECT_THAT(e.what(), HasSubstr("holds 2 of 11 sets"));
    EXPECT_THAT(e.what(), HasSubstr("CalibrationRunOptions::resume"));
  }
  EXPECT_FALSE(fs::exists(o.out));
  EXPECT_EQ(ReadJsonObject(o.out + ".checkpoint.json", "checkpoint")["sets"].size(), 2u);
  o.should_stop = {};
  o.resume = true;
  ASSERT_TRUE(CalibrateFilter(o).complete);
  EXPECT_EQ(WithoutTimings(ReadJsonObject(o.out, "filter")), expected);
  EXPECT_FALSE(fs::exists(o.out + ".checkpoint.json"));
}

TEST_F(CalibrationStop, JointStopsAfterAnIterationsCheckpointAndNotAfterTheLast) {
  CalibrateOptions o = Options(tmp_ / "joint.json");
  o.aggregate = AggregationMode::kJoint;
  int asks = 0;
  o.should_stop = [&asks] { return ++asks == 5; };
  try {
    CalibrateFilter(o);
    FAIL() << "not stopped";
  } catch (const CalibrationStopped& e) {
    EXPECT_TRUE(e.joint());
    EXPECT_EQ(e.done(), 5u);
    EXPECT_EQ(e.total(), 12u);
  }
  const json checkpoint = ReadJsonObject(o.out + ".checkpoint.json", "checkpoint");
  EXPECT_EQ(checkpoint["joint"]["curve"].size(), 5u);
  // Resumed, it is asked after iterations 6-11: the 6th ask stops it after iteration 11.
  o.resume = true;
  asks = 0;
  o.should_stop = [&asks] { return ++asks == 6; };
  EXPECT_THROW(CalibrateFilter(o), CalibrationStopped);
  EXPECT_EQ(ReadJsonObject(o.out + ".checkpoint.json", "checkpoint")["joint"]["curve"].size(), 11u);
  // Not asked after the last iteration: a callback that always says stop lets the run complete.
  o.should_stop = [] { return true; };
  ASSERT_TRUE(CalibrateFilter(o).complete);
  EXPECT_TRUE(fs::exists(o.out));
  EXPECT_FALSE(fs::exists(o.out + ".checkpoint.json"));
}

// The first SIGINT restores the default action, so a second one ends the process at once. The run
// is held after its first checkpoint (and never let go on), the second signal sent once the first
// was handled (seen in /proc).
TEST_F(CliInterrupt, ASecondInterruptKillsAtOnce) {
  const fs::path dir = tmp_ / "twice", log = tmp_ / "twice.log", hold = tmp_ / "held";
  fs::create_directories(dir);
  const fs::path checkpoint = dir / "filter.json.checkpoint.json";
  Child child(Calibrate(dir / "filter.json", {}), log, hold);
  ASSERT_TRUE(WaitForFile(child, hold)) << ReadText(log);
  SignalAndWaitUntilHandled(child, SIGINT);
  ASSERT_TRUE(child.running()) << ReadText(log);  // held: it cannot have ended
  child.Signal(SIGINT);
  const int status = child.Wait();
  ASSERT_TRUE(WIFSIGNALED(status)) << "status " << status << ": " << ReadText(log);
  EXPECT_EQ(WTERMSIG(status), SIGINT);
  // Killed: the checkpoint it was held after is complete.
  EXPECT_EQ(
      SetResultsFromJson(ReadJsonObject(checkpoint.string(), "checkpoint").at("sets"), "checkpoint")
          .size(),
      1u);
  EXPECT_FALSE(fs::exists(dir / "filter.json"));
}

// `experiment` stops in a calibration after a complete checkpoint; the same command continues it
// to the uninterrupted run's filter.
TEST_F(CliInterrupt, ExperimentStopsAndTheSameCommandContinues) {
  std::ofstream(tmp_ / "experiment.json") << R"({"name": "soak", "model": "tiny.prototxt",
    "weights": "tiny.caffemodel", "reference": "reference", "query": "query",
    "gt_tolerance": 1, "resize": "linear",
    "calibration": {"queries": [2, 5, 8, 11, 14, 17, 20, 23, 26, 29, 32], "hard_offset": 4,
                    "negatives": 2, "batch_size": 1},
    "extraction_layers": ["relu2"], "filter_layers": ["relu1"], "calibration_counts": [],
    "same_layer": false, "random_control": false})";
  auto experiment = [&](const std::string& name) {
    return std::vector<std::string>{"experiment",
                                    (tmp_ / "experiment.json").string(),
                                    "--quiet",
                                    "--out",
                                    (tmp_ / name).string(),
                                    "--cache-dir",
                                    (tmp_ / (name + "_cache")).string()};
  };
  const fs::path filter = fs::path("filters") / "relu2__relu1.json";
  ASSERT_EQ(Child(experiment("whole"), tmp_ / "whole.log").Wait(), 0)
      << ReadText(tmp_ / "whole.log");
  const json expected =
      WithoutTimings(ReadJsonObject((tmp_ / "whole" / filter).string(), "filter"));

  const fs::path log = tmp_ / "stopped.log";
  const fs::path checkpoint = tmp_ / "stopped" / (filter.string() + ".checkpoint.json");
  const fs::path hold = tmp_ / "held";
  Child child(experiment("stopped"), log, hold);
  ASSERT_TRUE(WaitForFile(child, hold)) << ReadText(log);
  SignalHeld(child, hold, SIGINT);
  const int status = child.Wait();
  const std::string message = ReadText(log);
  ASSERT_TRUE(WIFEXITED(status)) << "status " << status << ": " << message;
  EXPECT_EQ(WEXITSTATUS(status), 130) << message;
  EXPECT_THAT(message, HasSubstr("interrupted (SIGINT): experiment stopped"));
  EXPECT_FALSE(fs::exists(tmp_ / "stopped" / filter));
  EXPECT_EQ(
      SetResultsFromJson(ReadJsonObject(checkpoint.string(), "checkpoint").at("sets"), "checkpoint")
          .size(),
      1u);
  const std::string marker = "the same command continues it:\n  ";
  ASSERT_NE(message.find(marker), std::string::npos) << message;
  const size_t begin = message.find(marker) + marker.size();
  const std::string command = message.substr(begin, message.find('\n', begin) - begin);
  const testing::CommandResult resumed = testing::RunCommand(command);
  ASSERT_EQ(resumed.exit_code, 0) << command << "\n" << resumed.output;
  EXPECT_EQ(WithoutTimings(ReadJsonObject((tmp_ / "stopped" / filter).string(), "filter")),
            expected);
  EXPECT_FALSE(fs::exists(checkpoint));
  EXPECT_TRUE(fs::exists(tmp_ / "stopped" / "results.json"));
}

}  // namespace
}  // namespace vprfilter
