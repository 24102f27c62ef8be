#pragma once

// Library errors and warnings name the option fields they are about
// ("DescribeImagesOptions::batch_size must be >= 1, got 0"); the CLI's messages name its flags.
// Each command registers the flags it binds to library fields, and what the CLI shows has the
// fields replaced by the flags of the command that runs ("--batch must be >= 1, got 0").
//
// Binding a flag directly to a field of a default-constructed options struct also makes the
// struct the one place where the default is written: --help shows the field's value.

#include <string>

#include <CLI/CLI.hpp>

namespace vprfilter::cli {

// `flag` of `command` sets the library field `field` ("FilterSearchOptions::cap").
void BindFlag(const CLI::App& command, const std::string& flag, const std::string& field);

// The same for a flag that every command which has it binds to `field` (the flags that shared
// helpers add, e.g. the model flags).
void BindFlagEverywhere(const std::string& flag, const std::string& field);

// Adds `flag` writing to `value`, the library field named `field`, with the value it holds now
// (the struct's default) shown by --help.
template <class T>
CLI::Option* AddBoundOption(CLI::App& command, const std::string& flag, T& value,
                            const std::string& field, const std::string& help) {
  BindFlag(command, flag, field);
  return command.add_option(flag, value, help)->capture_default_str();
}

// Marks `command` as the one that runs; main.cc calls it when CLI11 starts parsing a command.
void SetRunningCommand(const CLI::App* command);

// `message` with every field bound by the running command (or everywhere) replaced by its flag.
// Only whole names are replaced: "FilterSearchOptions::batch_size" is not part of
// "...::batch_sizes".
std::string FieldsToFlags(const std::string& message);

// Prints "warning: <message>" on stderr, fields replaced by flags: the commands' WarningCallback.
void PrintWarning(const std::string& message);

}  // namespace vprfilter::cli
