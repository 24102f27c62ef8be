// vprfilter: visual place recognition with CNN feature-map filtering ("Filter Early, Match Late").

#include <cstdio>

#include <CLI/CLI.hpp>
#include <opencv2/core.hpp>

#include "commands.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/paths.h"

int main(int argc, char** argv) {
  // Images are decoded in parallel by our OpenMP loop (one image per thread) and the forward pass
  // uses oneDNN's OpenMP threads; OpenCV's own pool would only add threads fighting for the cores.
  cv::setNumThreads(1);
  CLI::App app{"vprfilter: visual place recognition with CNN feature-map filtering"};
  app.set_version_flag("--version", std::string("vprfilter ") + vprfilter::ToolkitVersion());
  app.require_subcommand(1);
  vprfilter::cli::RegisterInfo(app);
  vprfilter::cli::RegisterDescribe(app);
  vprfilter::cli::RegisterCalibrate(app);
  vprfilter::cli::RegisterExperiment(app);
  vprfilter::cli::RegisterEvaluate(app);
  vprfilter::cli::RegisterMatch(app);
  vprfilter::cli::RegisterRandomFilter(app);
  vprfilter::cli::RegisterImportFilter(app);
  vprfilter::cli::RegisterBuildDatabase(app);
  vprfilter::cli::RegisterLocalize(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const vprfilter::Error& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
