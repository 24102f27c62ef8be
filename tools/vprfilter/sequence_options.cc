#include "sequence_options.h"

#include "option_binding.h"
#include "vprfilter/core/error.h"

namespace vprfilter::cli {

SequenceOptions SequenceFlags::ToOptions() const {
  SequenceOptions o = options;
  o.placement = SequencePlacementFromString(placement);
  if (no_contrast_enhancement) o.contrast_enhancement = false;
  o.Check();
  return o;
}

void AddSequenceFlags(CLI::App& command, SequenceFlags& f) {
  const std::string group = "Sequence matching (docs/sequence.md)";
  AddBoundOption(command, "--ds", f.options.ds, "SequenceOptions::ds",
                 "Sequence length: a sequence covers ds + 1 query frames (odd: rounded up)")
      ->group(group);
  AddBoundOption(command, "--vmin", f.options.vmin, "SequenceOptions::vmin",
                 "Slowest trajectory, references per query frame")
      ->group(group);
  AddBoundOption(command, "--vmax", f.options.vmax, "SequenceOptions::vmax",
                 "Fastest trajectory (velocities step by 1 / ds from vmin)")
      ->group(group);
  AddBoundOption(command, "--contrast-window", f.options.contrast_window,
                 "SequenceOptions::contrast_window",
                 "Local contrast enhancement over references r - R/2 .. r + R/2 (even)")
      ->group(group);
  command
      .add_flag("--no-contrast-enhancement", f.no_contrast_enhancement,
                "Search the distances as given, without local contrast enhancement")
      ->group(group);
  BindFlag(command, "--no-contrast-enhancement", "SequenceOptions::contrast_enhancement");
  AddBoundOption(command, "--uniqueness-window", f.options.uniqueness_window,
                 "SequenceOptions::uniqueness_window",
                 "Uniqueness = best score / best score outside best +- window/2 (even)")
      ->group(group);
  command
      .add_option("--placement", f.placement,
                  "original: centred on the query (OpenSeqSLAM); causal: ending at the query")
      ->check(CLI::IsMember({"original", "causal"}))
      ->capture_default_str()
      ->group(group);
  BindFlag(command, "--placement", "SequenceOptions::placement");
}

void RequireSequenceFlag(const CLI::App& command, bool enabled, const std::string& enabling_flag) {
  if (enabled) return;
  for (const char* flag : {"--ds", "--vmin", "--vmax", "--contrast-window",
                           "--no-contrast-enhancement", "--uniqueness-window", "--placement"}) {
    if (command.get_option(flag)->count() > 0) {
      throw Error(std::string(flag) + " applies to sequence matching: add " + enabling_flag);
    }
  }
}

}  // namespace vprfilter::cli
