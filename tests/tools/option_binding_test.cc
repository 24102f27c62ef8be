// The CLI's mapping of library field names to its flags (tools/vprfilter/option_binding.h).

#include "option_binding.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>

namespace vprfilter::cli {
namespace {

TEST(OptionBinding, ReplacesTheRunningCommandsFields) {
  CLI::App app;
  CLI::App* first = app.add_subcommand("first");
  CLI::App* second = app.add_subcommand("second");
  BindFlag(*first, "--batch-size", "FilterSearchOptions::batch_size");
  BindFlag(*second, "--maps", "FilterSearchOptions::batch_size");
  BindFlagEverywhere("--model", "ModelSource::model");

  SetRunningCommand(first);
  EXPECT_EQ(FieldsToFlags("FilterSearchOptions::batch_size must be >= 1, got 0"),
            "--batch-size must be >= 1, got 0");
  SetRunningCommand(second);
  EXPECT_EQ(FieldsToFlags("FilterSearchOptions::batch_size must be >= 1, got 0"),
            "--maps must be >= 1, got 0");
  // Shared bindings apply to every command; unbound fields stay as they are.
  EXPECT_EQ(FieldsToFlags("ModelSource::model x.onnx: no; FilterSearchOptions::cap too"),
            "--model x.onnx: no; FilterSearchOptions::cap too");
  SetRunningCommand(nullptr);
  EXPECT_EQ(FieldsToFlags("FilterSearchOptions::batch_size"), "FilterSearchOptions::batch_size");
}

TEST(OptionBinding, ReplacesWholeNamesOnly) {
  CLI::App app;
  CLI::App* command = app.add_subcommand("whole");
  BindFlag(*command, "--weights", "ModelSource::weights");
  BindFlag(*command, "--window", "MatchPlaces(window)");
  SetRunningCommand(command);
  EXPECT_EQ(FieldsToFlags("ModelSource::weights: file w does not exist"),
            "--weights: file w does not exist");
  EXPECT_EQ(FieldsToFlags("ModelSource::weights_sha and X::ModelSource::weights"),
            "ModelSource::weights_sha and X::ModelSource::weights");
  EXPECT_EQ(FieldsToFlags("ModelSource::weights::x"), "ModelSource::weights::x");
  EXPECT_EQ(FieldsToFlags("MatchPlaces(window) must be >= 0; MatchPlaces(window)."),
            "--window must be >= 0; --window.");
  SetRunningCommand(nullptr);
}

// The longer of two fields sharing a prefix is replaced as a whole.
TEST(OptionBinding, LongerFieldsFirst) {
  CLI::App app;
  CLI::App* command = app.add_subcommand("prefix");
  BindFlag(*command, "--dir", "Options::dir");
  BindFlag(*command, "--options", "Options");
  SetRunningCommand(command);
  EXPECT_EQ(FieldsToFlags("Options::dir and Options"), "--dir and --options");
  SetRunningCommand(nullptr);
}

TEST(OptionBinding, BoundOptionsShowTheStructDefault) {
  struct Options {
    int batch_size = 16;
  } options;
  CLI::App app;
  CLI::App* command = app.add_subcommand("defaults");
  CLI::Option* option = AddBoundOption(*command, "--batch", options.batch_size,
                                       "Options::batch_size", "Images per pass");
  EXPECT_EQ(option->get_default_str(), "16");
  EXPECT_THAT(command->help(), ::testing::HasSubstr("--batch INT=16"));
  app.parse("defaults --batch 3", false);
  EXPECT_EQ(options.batch_size, 3);
}

}  // namespace
}  // namespace vprfilter::cli
