#include <fmt/format.h>

#include "commands.h"
#include "option_binding.h"
#include "vprfilter/calibration/random_filter.h"
#include "vprfilter/core/error.h"
#include "vprfilter/filtering/feature_map_filter.h"

namespace vprfilter::cli {
namespace {

struct RandomFilterFlags {
  std::string like, out;
  RandomFilterOptions options;  // --seed writes into it
  int64_t channels = 0;         // RandomFilterOptions::channels when given
  CLI::Option* channels_option = nullptr;
};

void RunRandomFilter(const RandomFilterFlags& f) {
  const FeatureMapFilter like = ReadFeatureMapFilter(f.like);
  RandomFilterOptions options = f.options;
  if (f.channels_option->count() > 0) options.channels = f.channels;
  const FeatureMapFilter filter = MakeRandomFilter(like, f.like, options);
  WriteFeatureMapFilter(f.out, filter);
  fmt::print(stderr, "wrote {}: {} random channels of layer '{}' (seed {})\n", f.out,
             filter.removed_channels.size(), filter.filter_layer, options.seed);
}

}  // namespace

void RegisterRandomFilter(CLI::App& app) {
  auto* command = app.add_subcommand(
      "random-filter",
      "Control filter: as many channels as a calibrated filter removes, from the same layer, "
      "chosen uniformly at random");
  auto f = std::make_shared<RandomFilterFlags>();
  command->add_option("--like", f->like, "Calibrated filter JSON whose layer and count to copy")
      ->required();
  command->add_option("--out", f->out, "Output filter JSON")->required();
  AddBoundOption(*command, "--seed", f->options.seed, "RandomFilterOptions::seed",
                 "Seed of the draw");
  f->channels_option =
      command
          ->add_option("--channels", f->channels,
                       "Channels of the filter layer, when --like has no \"channels\" field")
          ->check(CLI::PositiveNumber);
  BindFlag(*command, "--channels", "RandomFilterOptions::channels");
  command->callback([f]() { RunRandomFilter(*f); });
}

}  // namespace vprfilter::cli
