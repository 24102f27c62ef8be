#include "usage_error.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <numeric>
#include <vector>

namespace vprfilter::cli {
namespace {

// Edit distance, for "did you mean".
size_t Distance(const std::string& a, const std::string& b) {
  std::vector<size_t> row(b.size() + 1);
  std::iota(row.begin(), row.end(), 0);
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diagonal = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = up;
    }
  }
  return row[b.size()];
}

// The candidate closest to `given` if it is close (a typo), else "".
std::string Closest(const std::string& given, const std::vector<std::string>& candidates) {
  std::string best;
  size_t best_distance = std::max<size_t>(2, given.size() / 3) + 1;
  for (const std::string& c : candidates) {
    const size_t d = Distance(given, c);
    if (d < best_distance) best = c, best_distance = d;
  }
  return best;
}

std::vector<std::string> CommandNames(const CLI::App& app) {
  std::vector<std::string> names;
  for (const CLI::App* c : app.get_subcommands([](const CLI::App*) { return true; })) {
    names.push_back(c->get_name());
  }
  return names;
}

std::vector<std::string> FlagNames(const CLI::App& command) {
  std::vector<std::string> names;
  for (const CLI::Option* o : command.get_options()) {
    for (const std::string& n : o->get_lnames()) names.push_back("--" + n);
  }
  return names;
}

// The flag of `command` that `text` names first (the longest at the earliest place), or null.
const CLI::Option* OptionNamedIn(const CLI::App& command, const std::string& text) {
  const CLI::Option* found = nullptr;
  size_t found_at = std::string::npos, found_size = 0;
  for (const CLI::Option* o : command.get_options()) {
    const std::string name = o->get_name();
    if (name.empty()) continue;
    const size_t at = text.find(name);
    if (at == std::string::npos) continue;
    if (at < found_at || (at == found_at && name.size() > found_size)) {
      found = o, found_at = at, found_size = name.size();
    }
  }
  return found;
}

// The type without a validator's part: "FLOAT" of "FLOAT:FLOAT in [0 - 1]".
std::string BaseType(const CLI::Option& o) {
  const std::string type = o.get_type_name();
  return type.substr(0, type.find(':'));
}

// "--threads INT", "CONFIG".
std::string Form(const CLI::Option& o) {
  const std::string type = BaseType(o);
  if (o.get_positional() || type.empty()) return o.get_name();
  return o.get_name() + " " + type;
}

// What a value of the option is, in words: its validator's ("one of {cosine,sad}", "FLOAT in
// [0 - 1]", "a positive number"), or its type's.
std::string Expected(const CLI::Option& o) {
  const std::string type = o.get_type_name();
  const size_t colon = type.find(':');
  if (colon != std::string::npos) {
    const std::string check = type.substr(colon + 1);
    const bool integer = type.rfind("INT", 0) == 0 || type.rfind("UINT", 0) == 0;
    if (check == "POSITIVE") return integer ? "a positive integer" : "a positive number";
    if (check == "NONNEGATIVE") return integer ? "a non-negative integer" : "a non-negative number";
    if (check.rfind("{", 0) == 0) return "one of " + check;
    return check;
  }
  if (type == "INT") return "an integer";
  if (type == "UINT") return "a non-negative integer";
  if (type == "FLOAT") return "a number";
  if (type == "BOOLEAN") return "true or false";
  return type.empty() ? "a value" : type;
}

std::string Given(const CLI::Option& o) {
  std::string text;
  for (const std::string& r : o.results()) text += (text.empty() ? "" : " ") + r;
  return text;
}

std::string UnknownOption(const CLI::App& where, const std::string& arg) {
  const std::string name = arg.substr(0, arg.find('='));
  const std::string close = Closest(name, FlagNames(where));
  return fmt::format("unknown option {}{}", name,
                     close.empty() ? "" : fmt::format(" (did you mean {}?)", close));
}

std::string UnknownCommand(const CLI::App& app, const std::string& name) {
  const std::vector<std::string> commands = CommandNames(app);
  const std::string close = Closest(name, commands);
  return fmt::format("unknown command '{}'{} (commands: {})", name,
                     close.empty() ? "" : fmt::format(", did you mean '{}'?", close),
                     fmt::join(commands, ", "));
}

// The "error: " line's text.
std::string Describe(const CLI::App& app, const CLI::App* command, const CLI::ParseError& e) {
  const std::string what = e.what();
  if (command == nullptr) {
    // Before any command: nothing given, an unknown command, or a flag before the command.
    const std::vector<std::string> rest = app.remaining();
    if (rest.empty()) {
      return fmt::format("no command given (commands: {})", fmt::join(CommandNames(app), ", "));
    }
    if (rest.front().rfind("-", 0) == 0) return UnknownOption(app, rest.front());
    return UnknownCommand(app, rest.front());
  }
  // An unknown flag first: CLI11 checks the required flags before it complains about extras, and
  // "--model is required" would hide the typo in "--modle".
  std::vector<std::string> rest = command->remaining();
  if (rest.empty()) rest = app.remaining();  // given before the command
  for (const std::string& arg : rest) {
    if (arg.rfind("-", 0) == 0) return UnknownOption(*command, arg);
  }
  const CLI::Option* o = OptionNamedIn(*command, what);
  switch (static_cast<CLI::ExitCodes>(e.get_exit_code())) {
    case CLI::ExitCodes::ExtrasError: {
      if (rest.empty()) break;
      const bool positionals =
          !command->get_options([](const CLI::Option* x) { return x->get_positional(); }).empty();
      return fmt::format(
          "unexpected argument '{}'{}", rest.front(),
          positionals ? ""
                      : fmt::format(" ({} takes no positional arguments)", command->get_name()));
    }
    case CLI::ExitCodes::RequiredError:
      if (o == nullptr) break;
      if (o->get_positional()) {
        return fmt::format("{} is required ({})", o->get_name(), o->get_description());
      }
      return fmt::format("{} is required (expected {})", o->get_name(), Form(*o));
    case CLI::ExitCodes::ConversionError:
    case CLI::ExitCodes::ValidationError:
      if (o == nullptr) break;
      // A flag given a value (--force=abc): CLI11 takes true/false or a number there.
      if (o->get_expected_min() == 0) {
        return fmt::format("{}: expected no value (or true/false), got '{}'", o->get_name(),
                           Given(*o));
      }
      return fmt::format("{}: expected {}, got '{}'", o->get_name(), Expected(*o), Given(*o));
    case CLI::ExitCodes::ArgumentMismatch:
      if (o == nullptr) break;
      if (o->results().empty()) {
        return fmt::format("{} needs a value (expected {})", o->get_name(), Form(*o));
      }
      return fmt::format("{}: wrong number of values, got '{}' (expected {})", o->get_name(),
                         Given(*o), Form(*o));
    default:
      break;
  }
  return what;  // RequiresError, ExcludesError: "--a excludes --b"
}

}  // namespace

std::string UsageErrorMessage(const CLI::App& app, const CLI::ParseError& error) {
  const std::vector<CLI::App*> parsed = app.get_subcommands();
  const CLI::App* command = parsed.empty() ? nullptr : parsed.front();
  const std::string help =
      command == nullptr ? "vprfilter --help" : "vprfilter " + command->get_name() + " --help";
  return fmt::format("error: {}\nrun '{}'\n", Describe(app, command, error), help);
}

}  // namespace vprfilter::cli
