// vprfilter localize: online place recognition of a folder of frames or a video against a place
// database. One JSON line per frame (docs/cli.md, "localize"), flushed as soon as the frame is
// done so that the output can be followed or piped (--out -).

#include <filesystem>
#include <iostream>
#include <memory>
#include <optional>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/videoio.hpp>

#include "commands.h"
#include "index_options.h"
#include "model_options.h"
#include "option_binding.h"
#include "parallel_cli.h"
#include "progress_output.h"
#include "sequence_options.h"
#include "vprfilter/core/atomic_file.h"
#include "vprfilter/core/error.h"
#include "vprfilter/facade/localize_images.h"
#include "vprfilter/facade/localizer.h"
#include "vprfilter/preprocessing/image_folder.h"
#include "vprfilter/preprocessing/preprocessing.h"

namespace vprfilter::cli {
namespace {

struct LocalizeFlags {
  std::string database, images, video, out;
  std::string model, weights;  // where the database's model files are now, if they moved
  int threads = 0;
  LocalizerOptions options;
  bool sequence = false;
  SequenceFlags sequence_flags;
  bool quiet = false;
};

// Where the lines go: stdout, or a temporary file renamed into place when the run completes.
class LineSink {
 public:
  explicit LineSink(const std::string& out) {
    if (out != "-") file_ = std::make_unique<AtomicFileWriter>(out, false);
  }
  void Write(const nlohmann::ordered_json& line) { WriteText(line.dump() + '\n'); }
  void WriteText(const std::string& lines) {
    std::ostream& out = file_ ? static_cast<std::ostream&>(file_->stream()) : std::cout;
    out << lines;
    out.flush();
  }
  void Commit() {
    if (file_) file_->Commit();
  }

 private:
  std::unique_ptr<AtomicFileWriter> file_;
};

// The frame's line: `line` (where the frame came from) with its localization or its error.
nlohmann::ordered_json FrameLine(nlohmann::ordered_json line, const FrameLocalization& frame,
                                 const PlaceDatabase& database) {
  if (frame.localization) {
    line.update(LocalizationToJson(*frame.localization, database));
  } else {
    line["error"] = frame.error;
  }
  return line;
}

void RunLocalize(const LocalizeFlags& f, const CLI::App& command) {
  RequireSequenceFlag(command, f.sequence, "--sequence");
  if (f.images.empty() == f.video.empty()) throw Error("give one of --images DIR or --video FILE");
  if (NumRanks() > 1 && (!f.video.empty() || f.sequence)) {
    // Before the model loads on every rank; LocalizeImages refuses the sequence too.
    throw Error(std::string(f.sequence ? "--sequence" : "--video") +
                " localizes frame after frame and runs in one process only for now; start it "
                "without mpirun");
  }
  if (f.out != "-" && std::filesystem::is_directory(f.out)) {
    throw Error("--out " + f.out + ": is a folder, expected a file (or - for stdout)");
  }
  LocalizerOptions options = f.options;
  if (f.sequence) options.sequence = f.sequence_flags.ToOptions();
  options.Check();  // its fields name the flags (main.cc)
  // Everything that can fail is checked before the first line is written.
  std::vector<std::string> images;
  std::optional<cv::VideoCapture> video;
  if (!f.images.empty()) {
    images = ListImages(f.images);
  } else {
    if (!std::filesystem::is_regular_file(f.video)) {
      throw Error("--video " + f.video + " does not exist or is not a file");
    }
    video.emplace(f.video);
    if (!video->isOpened()) throw Error("--video " + f.video + ": OpenCV cannot open it");
  }
  DescriberOverrides overrides;
  overrides.model = f.model;
  overrides.weights = f.weights;
  overrides.num_threads = f.threads;
  overrides.warning = PrintWarning;
  const auto localizer =
      std::make_unique<Localizer>(Localizer::Open(f.database, options, overrides));
  const PlaceDatabase& database = localizer->database();

  // Only the root writes; the library hands it every rank's frames in order.
  std::optional<LineSink> sink;
  if (IsRootRank()) sink.emplace(f.out);
  LocalizationCounts counts;
  if (!images.empty()) {
    std::unique_ptr<ProgressReporter> progress;
    LocalizeImagesOptions run;
    run.communicator = communicator();
    run.on_frame = [&](const FrameLocalization& frame) {
      const std::string file = std::filesystem::path(images[frame.frame]).filename().string();
      sink->Write(FrameLine({{"frame", frame.frame}, {"file", file}}, frame, database));
    };
    run.progress = [&](size_t done, size_t total) {
      if (!progress)
        progress = std::make_unique<ProgressReporter>("localize", total, f.quiet, "frame");
      progress->Update(done);
    };
    counts = LocalizeImages(*localizer, images, run);
    if (!IsRootRank()) return;
  } else {
    const double count = video->get(cv::CAP_PROP_FRAME_COUNT);
    ProgressReporter progress("localize", count > 0 ? static_cast<size_t>(count) : 0, f.quiet,
                              "frame");
    cv::Mat frame;
    while (video->grab()) {
      const double time_s = video->get(cv::CAP_PROP_POS_MSEC) / 1000.0;
      video->retrieve(frame);
      const FrameLocalization result =
          LocalizeFrame(*localizer, static_cast<size_t>(counts.frames), [&] { return frame; });
      counts.Add(result);
      sink->Write(FrameLine({{"frame", result.frame}, {"time_s", time_s}}, result, database));
      if (count > 0) {
        progress.Update(std::min<size_t>(counts.frames, static_cast<size_t>(count)));
      }
    }
  }
  sink->Commit();
  if (!f.quiet) {
    fmt::print(stderr, "localized {} frames ({} accepted, {} failed) against {} references\n",
               counts.frames, counts.accepted, counts.failed, database.size());
    if (options.sequence) {
      fmt::print(stderr, "sequence matching (causal, ds {}): {} frames accepted\n",
                 options.sequence->EffectiveDs(), counts.sequence_accepted);
    }
  }
}

}  // namespace

void RegisterLocalize(CLI::App& app) {
  auto* command = app.add_subcommand(
      "localize",
      "Localize every frame of a folder or a video against a place database (one JSON line per "
      "frame)");
  auto f = std::make_shared<LocalizeFlags>();
  command->add_option("--database", f->database, "Place database from `build-database`")
      ->required();
  command->add_option("--images", f->images, "Folder of frames (natural sort order)");
  command->add_option("--video", f->video, "Video file (anything OpenCV's videoio reads)");
  command->add_option("--out", f->out, "Output .jsonl, or - for stdout")->required();
  command->add_option("--top", f->options.search.k, "Nearest references reported per frame")
      ->capture_default_str();
  command
      ->add_option("--min-quality", f->options.min_quality,
                   "Accept a match when its quality is <= Q (lower = more distinctive; 1 "
                   "accepts all)")
      ->capture_default_str();
  command->add_option("--window", f->options.search.window, "Quality window in reference frames")
      ->capture_default_str();
  AddIndexSearchFlags(*command, f->options.search.index);
  command->add_option("--model", f->model,
                      "The database's model file or card, if it moved (its SHA-256 must match)");
  command->add_option("--weights", f->weights, "The database's Caffe weights, if they moved");
  command->add_option("--threads", f->threads, "Threads for the forward pass (default: all cores)");
  command->add_flag("--sequence", f->sequence,
                    "Also match each frame as the end of a sequence with the frames before it "
                    "(causal SeqSLAM, docs/sequence.md)");
  BindFlag(*command, "--sequence", "LocalizerOptions::sequence");
  f->sequence_flags.placement = ToString(SequencePlacement::kCausal);  // the only one online
  AddSequenceFlags(*command, f->sequence_flags);
  command->add_flag("--quiet", f->quiet, "No progress output");
  command->callback([f, command]() { RunLocalize(*f, *command); });
}

}  // namespace vprfilter::cli
