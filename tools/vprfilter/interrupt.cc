#include "interrupt.h"

#include <signal.h>

#include <algorithm>
#include <atomic>
#include <iterator>
#include <vector>

#include "parallel_cli.h"

namespace vprfilter::cli {
namespace {

// The signal that asked to stop (0: none yet). Lock-free, so that the signal handler may set it.
std::atomic<int> interrupted_by{0};
static_assert(std::atomic<int>::is_always_lock_free);

constexpr int kStopSignals[] = {SIGINT, SIGTERM};
struct sigaction previous_actions[std::size(kStopSignals)];

// The first stop signal wins: a SIGTERM after Ctrl-C does not change what the exit status says.
extern "C" void OnStopSignal(int signal_number) {
  int none = 0;
  interrupted_by.compare_exchange_strong(none, signal_number);
}

std::vector<std::string>& CommandLine() {
  static std::vector<std::string> words;
  return words;
}

// Single quotes unless the word is made of characters no shell treats specially.
std::string ShellQuoted(const std::string& word) {
  bool plain = !word.empty();
  for (char c : word) {
    const bool safe = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                      std::string("@%+=:,./_-").find(c) != std::string::npos;
    plain = plain && safe;
  }
  if (plain) return word;
  std::string quoted = "'";
  for (char c : word) quoted += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return quoted + "'";
}

}  // namespace

void SetCommandLine(int argc, const char* const* argv) { CommandLine().assign(argv, argv + argc); }

std::string CommandLineWith(const std::string& flag) {
  std::vector<std::string> words;
  for (const std::string& word : CommandLine()) words.push_back(ShellQuoted(word));
  if (!flag.empty() &&
      std::find(CommandLine().begin(), CommandLine().end(), flag) == CommandLine().end()) {
    words.push_back(flag);
  }
  std::string text;
  for (const std::string& word : words) {
    if (!text.empty()) text.push_back(' ');
    text.append(word);
  }
  return text;
}

ScopedInterruptHandler::ScopedInterruptHandler() {
  if (NumRanks() > 1) return;
  interrupted_by.store(0);
  struct sigaction action {};
  action.sa_handler = OnStopSignal;
  sigemptyset(&action.sa_mask);
  // The first signal restores its default action: a second one of the same kind kills at once.
  action.sa_flags = SA_RESETHAND;
  installed_ = true;
  for (size_t i = 0; i < std::size(kStopSignals); ++i) {
    installed_ = installed_ && ::sigaction(kStopSignals[i], &action, &previous_actions[i]) == 0;
  }
}

ScopedInterruptHandler::~ScopedInterruptHandler() {
  if (!installed_) return;
  for (size_t i = 0; i < std::size(kStopSignals); ++i) {
    ::sigaction(kStopSignals[i], &previous_actions[i], nullptr);
  }
}

StopCallback ScopedInterruptHandler::should_stop() const {
  if (!installed_) return {};
  return [] { return interrupted_by.load() != 0; };
}

Interrupted::Interrupted(const std::string& message)
    : std::runtime_error(message), signal_number_(interrupted_by.load()) {
  if (signal_number_ == 0) signal_number_ = SIGINT;
}

int Interrupted::exit_status() const { return 128 + signal_number_; }

std::string Interrupted::SignalName() {
  return interrupted_by.load() == SIGTERM ? "SIGTERM" : "SIGINT";
}

}  // namespace vprfilter::cli
