#include "interrupt.h"

#include <signal.h>

#include <algorithm>
#include <atomic>
#include <vector>

#include "parallel_cli.h"

namespace vprfilter::cli {
namespace {

// Lock-free, so that the signal handler may set it.
std::atomic<bool> interrupted{false};
static_assert(std::atomic<bool>::is_always_lock_free);

struct sigaction previous_action;

extern "C" void OnInterrupt(int) { interrupted.store(true); }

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
  interrupted.store(false);
  struct sigaction action {};
  action.sa_handler = OnInterrupt;
  sigemptyset(&action.sa_mask);
  // The first SIGINT restores the default action: a second one kills at once.
  action.sa_flags = SA_RESETHAND;
  installed_ = ::sigaction(SIGINT, &action, &previous_action) == 0;
}

ScopedInterruptHandler::~ScopedInterruptHandler() {
  if (installed_) ::sigaction(SIGINT, &previous_action, nullptr);
}

StopCallback ScopedInterruptHandler::should_stop() const {
  if (!installed_) return {};
  return [] { return interrupted.load(); };
}

}  // namespace vprfilter::cli
