// The library's main use in one program: calibrate a filter on a few image pairs of the
// deployment environment, build a place database of the reference traverse with it, save and
// reload the database, and localize every frame of the query traverse against it.
//
//   calibrate_and_localize MODEL FILTER_LAYER EXTRACT_LAYER REFERENCE_DIR QUERY_DIR CALIB
//                          HARD_OFFSET TOLERANCE OUT_DIR
//
// CALIB is the calibration query indices S:T:E; the traverses are frame-aligned, so a frame is
// localized correctly when its best reference lies within TOLERANCE frames of its own index.

#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

#include <vprfilter/vprfilter.h>

#include "vprfilter/preprocessing/image_folder.h"

int main(int argc, char** argv) {
  if (argc != 10) {
    std::fprintf(stderr,
                 "usage: %s MODEL FILTER_LAYER EXTRACT_LAYER REFERENCE_DIR QUERY_DIR CALIB "
                 "HARD_OFFSET TOLERANCE OUT_DIR\n",
                 argv[0]);
    return 2;
  }
  namespace fs = std::filesystem;
  const fs::path out = argv[9];
  try {
    fs::create_directories(out);
    // 1. Calibrate: which maps of FILTER_LAYER hurt matching at EXTRACT_LAYER.
    vprfilter::CalibrateOptions calibrate;
    calibrate.model.model = argv[1];
    calibrate.search.filter_layer = argv[2];
    calibrate.search.extract_layer = argv[3];
    calibrate.reference_dir = argv[4];
    calibrate.query_dir = argv[5];
    calibrate.calib = argv[6];
    calibrate.sets.hard_offset = std::stoll(argv[7]);
    calibrate.gt_tolerance = std::stoll(argv[8]);
    calibrate.out = (out / "filter.json").string();
    const vprfilter::CalibrationRunResult calibrated = vprfilter::CalibrateFilter(calibrate);
    std::printf("calibrated: %zu of %lld maps of %s removed\n",
                calibrated.record.removed_channels.size(),
                static_cast<long long>(calibrated.record.channels), argv[2]);

    // 2. A place database of the reference traverse, described with the filter.
    vprfilter::DescriberOptions describe;
    describe.model.model = argv[1];
    describe.layer = argv[3];
    describe.filter_path = calibrate.out;
    auto describer = std::make_shared<const vprfilter::Describer>(describe);
    const std::vector<std::string> references = vprfilter::ListImages(argv[4]);
    vprfilter::PlaceDatabase database(*describer);  // records the describer with the rows
    database.Add(describer->DescribeFiles(references));
    const std::string database_path = (out / "references.vpr").string();
    database.Save(database_path);

    // 3. Localize every query frame, one at a time, as a robot would: the saved file alone
    // opens the localizer (its describer is rebuilt from the record in the database).
    vprfilter::LocalizerOptions options;
    options.search.window = std::stoll(argv[8]);
    const vprfilter::Localizer localizer = vprfilter::Localizer::Open(database_path, options);
    const std::vector<std::string> queries = vprfilter::ListImages(argv[5]);
    const long long tolerance = std::stoll(argv[8]);
    size_t correct = 0;
    for (size_t i = 0; i < queries.size(); ++i) {
      const vprfilter::Localization l = localizer.LocalizeFile(queries[i]);
      correct += std::llabs(l.best - static_cast<long long>(i)) <= tolerance;
    }
    std::printf("localized %zu frames against %lld references: %zu within %lld frames (%.1f %%)\n",
                queries.size(), static_cast<long long>(localizer.database().size()), correct,
                tolerance, 100.0 * correct / queries.size());
  } catch (const vprfilter::Error& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
