#pragma once

// A malformed command line (docs/cli.md, "Errors and exit status"): an unknown flag or command, a
// missing required flag, a value that does not parse or is not allowed. CLI11 reports these as
// ParseErrors with texts and exit codes of its own (104-109); the CLI prints one line
// "error: ..." naming the flag and the form it expects, then "run 'vprfilter CMD --help'", and
// exits with kUsageExitStatus.

#include <string>

#include <CLI/CLI.hpp>

namespace vprfilter::cli {

inline constexpr int kUsageExitStatus = 2;

// The two lines (each ended by '\n') for `error`, which is not a CLI::Success (--help and
// --version print through app.exit). `app` is the top-level app that threw it.
std::string UsageErrorMessage(const CLI::App& app, const CLI::ParseError& error);

}  // namespace vprfilter::cli
