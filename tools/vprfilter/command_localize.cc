// vprfilter localize: online place recognition of a folder of frames or a video against a place
// database. One JSON line per frame (docs/cli.md, "localize"), flushed as soon as the frame is
// done so that the output can be followed or piped (--out -).

#include <cstdio>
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
#include "vprfilter/facade/localizer.h"
#include "vprfilter/parallel/distribute.h"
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

void RunLocalize(const LocalizeFlags& f, const CLI::App& command) {
  RequireSequenceFlag(command, f.sequence, "--sequence");
  if (f.images.empty() == f.video.empty()) throw Error("give one of --images DIR or --video FILE");
  // Frames over the ranks needs frames that do not depend on each other (docs/scaling.md).
  const bool parallel = NumRanks() > 1;
  if (parallel && (f.sequence || !f.video.empty())) {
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

  // Only the root writes; in a parallel run the other ranks keep their lines for it.
  std::optional<LineSink> sink;
  if (IsRootRank()) sink.emplace(f.out);
  std::string kept;
  int64_t frames = 0, failed = 0, accepted = 0, sequence_accepted = 0;
  // `read_error`: why the frame could not be read, if it could not.
  const auto emit = [&](nlohmann::ordered_json line, const cv::Mat& frame,
                        const std::string& read_error) {
    try {
      if (!read_error.empty()) throw Error(read_error);
      if (frame.empty()) throw Error("the frame could not be decoded");
      line.update(LocalizationToJson(localizer->Localize(frame), database));
      accepted += line["accepted"].get<bool>();
      if (line.contains("sequence")) sequence_accepted += line["sequence"].value("accepted", false);
    } catch (const std::exception& e) {
      line["error"] = e.what();
      ++failed;
    }
    if (sink) {
      sink->Write(line);
    } else {
      kept += line.dump() + '\n';
    }
    ++frames;
  };
  if (!images.empty()) {
    // Rank r localizes the r-th contiguous block of frames; rank 0's is the first, so it streams
    // its lines and appends the others' in order.
    const ItemBlock block = parallel
                                ? BlockOfRank(images.size(), 1, communicator()->rank(), NumRanks())
                                : ItemBlock{0, images.size()};
    ProgressReporter progress("localize", block.size(), f.quiet, "frame");
    for (size_t i = block.begin; i < block.end; ++i) {
      nlohmann::ordered_json line = {
          {"frame", i}, {"file", std::filesystem::path(images[i]).filename().string()}};
      cv::Mat frame;
      std::string read_error;
      try {
        frame = ReadImage(images[i]);
      } catch (const std::exception& e) {
        read_error = e.what();
      }
      emit(line, frame, read_error);
      progress.Update(i + 1 - block.begin);
    }
    if (parallel) {
      const std::vector<std::string> parts =
          communicator()->Gather(fmt::format("{} {} {}\n", frames, failed, accepted) + kept);
      for (size_t r = 1; r < parts.size(); ++r) {
        const size_t newline = parts[r].find('\n');
        int64_t n = 0, bad = 0, good = 0;
        std::sscanf(parts[r].c_str(), "%ld %ld %ld", &n, &bad, &good);
        frames += n;
        failed += bad;
        accepted += good;
        sink->WriteText(parts[r].substr(newline + 1));
      }
      if (!IsRootRank()) return;
    }
  } else {
    const double count = video->get(cv::CAP_PROP_FRAME_COUNT);
    ProgressReporter progress("localize", count > 0 ? static_cast<size_t>(count) : 0, f.quiet,
                              "frame");
    while (video->grab()) {
      const double time_s = video->get(cv::CAP_PROP_POS_MSEC) / 1000.0;
      cv::Mat frame;
      video->retrieve(frame);
      emit(nlohmann::ordered_json{{"frame", frames}, {"time_s", time_s}}, frame, "");
      if (count > 0) progress.Update(std::min<size_t>(frames, static_cast<size_t>(count)));
    }
  }
  sink->Commit();
  if (!f.quiet) {
    fmt::print(stderr, "localized {} frames ({} accepted, {} not decoded) against {} references\n",
               frames, accepted, failed, database.size());
    if (options.sequence) {
      fmt::print(stderr, "sequence matching (causal, ds {}): {} frames accepted\n",
                 options.sequence->EffectiveDs(), sequence_accepted);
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
