#include "option_binding.h"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <map>
#include <utility>
#include <vector>

namespace vprfilter::cli {
namespace {

using Bindings = std::vector<std::pair<std::string, std::string>>;  // (field, flag)

struct Registry {
  std::map<const CLI::App*, Bindings> per_command;
  Bindings everywhere;
  const CLI::App* running = nullptr;
};

Registry& TheRegistry() {
  static Registry registry;
  return registry;
}

bool IsIdentifierChar(char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_'; }

// Whether text[at, end) is a whole qualified name: "ModelSource::weights: ..." contains the field
// ModelSource::weights, "ModelSource::weights_sha" and "X::ModelSource::weights" do not.
bool IsWholeName(const std::string& text, size_t at, size_t end) {
  if (at > 0 && (IsIdentifierChar(text[at - 1]) || text[at - 1] == ':')) return false;
  if (end == text.size()) return true;
  if (IsIdentifierChar(text[end])) return false;
  return !(text[end] == ':' && end + 1 < text.size() && text[end + 1] == ':');
}

// Replaces whole occurrences of `field` in `text` by `flag`.
void ReplaceField(std::string& text, const std::string& field, const std::string& flag) {
  for (size_t at = text.find(field); at != std::string::npos; at = text.find(field, at)) {
    const size_t end = at + field.size();
    if (!IsWholeName(text, at, end)) {
      at = end;
      continue;
    }
    text.replace(at, field.size(), flag);
    at += flag.size();
  }
}

}  // namespace

void BindFlag(const CLI::App& command, const std::string& flag, const std::string& field) {
  TheRegistry().per_command[&command].emplace_back(field, flag);
}

void BindFlagEverywhere(const std::string& flag, const std::string& field) {
  TheRegistry().everywhere.emplace_back(field, flag);
}

void SetRunningCommand(const CLI::App* command) { TheRegistry().running = command; }

std::string FieldsToFlags(const std::string& message) {
  const Registry& registry = TheRegistry();
  Bindings all = registry.everywhere;
  const auto own = registry.per_command.find(registry.running);
  if (own != registry.per_command.end()) {
    // The command's own bindings win over the shared ones.
    all.insert(all.begin(), own->second.begin(), own->second.end());
  }
  std::stable_sort(all.begin(), all.end(),
                   [](const auto& a, const auto& b) { return a.first.size() > b.first.size(); });
  std::string text = message;
  for (const auto& [field, flag] : all) ReplaceField(text, field, flag);
  return text;
}

void PrintWarning(const std::string& message) {
  fmt::print(stderr, "warning: {}\n", FieldsToFlags(message));
}

}  // namespace vprfilter::cli
