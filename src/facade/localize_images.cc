#include "vprfilter/facade/localize_images.h"

#include <nlohmann/json.hpp>

#include "vprfilter/core/error.h"
#include "vprfilter/parallel/distribute.h"
#include "vprfilter/preprocessing/preprocessing.h"

namespace vprfilter {
namespace {

// A rank's outcomes as rank 0 receives them. Without sequence matching (never over several ranks)
// a Localization is these fields; JSON keeps every float and double exactly.
std::string FramesToBytes(const std::vector<FrameLocalization>& frames) {
  nlohmann::json list = nlohmann::json::array();
  for (const FrameLocalization& f : frames) {
    nlohmann::json item = {{"frame", f.frame}, {"error", f.error}};
    if (f.localization) {
      const Localization& l = *f.localization;
      item["localization"] = {{"best", l.best},
                              {"best_name", l.best_name},
                              {"distance", l.distance},
                              {"quality", l.quality},
                              {"accepted", l.accepted},
                              {"top", l.top},
                              {"top_distances", l.top_distances}};
    }
    list.push_back(std::move(item));
  }
  return list.dump();
}

std::vector<FrameLocalization> FramesFromBytes(const std::string& bytes) {
  std::vector<FrameLocalization> frames;
  for (const nlohmann::json& item : nlohmann::json::parse(bytes)) {
    FrameLocalization f;
    f.frame = item.at("frame").get<size_t>();
    f.error = item.at("error").get<std::string>();
    if (item.contains("localization")) {
      const nlohmann::json& j = item["localization"];
      Localization l;
      l.best = j.at("best").get<int64_t>();
      l.best_name = j.at("best_name").get<std::string>();
      l.distance = j.at("distance").get<float>();
      l.quality = j.at("quality").get<double>();
      l.accepted = j.at("accepted").get<bool>();
      l.top = j.at("top").get<std::vector<int64_t>>();
      l.top_distances = j.at("top_distances").get<std::vector<float>>();
      f.localization = std::move(l);
    }
    frames.push_back(std::move(f));
  }
  return frames;
}

}  // namespace

void LocalizationCounts::Add(const FrameLocalization& frame) {
  ++frames;
  if (!frame.localization) {
    ++failed;
    return;
  }
  accepted += frame.localization->accepted;
  sequence_accepted += frame.localization->sequence_accepted;
}

FrameLocalization LocalizeFrame(const Localizer& localizer, size_t index,
                                const std::function<cv::Mat()>& read) {
  FrameLocalization result;
  result.frame = index;
  try {
    const cv::Mat frame = read();
    if (frame.empty()) throw Error("the frame could not be decoded");
    result.localization = localizer.Localize(frame);
  } catch (const std::exception& e) {
    result.error = e.what();
  }
  return result;
}

LocalizationCounts LocalizeImages(const Localizer& localizer,
                                  const std::vector<std::string>& images,
                                  const LocalizeImagesOptions& options) {
  Communicator& comm = CommunicatorOrSingle(options.communicator);
  if (comm.size() > 1 && localizer.options().sequence) {
    throw Error(
        "LocalizerOptions::sequence localizes frame after frame and runs in one process only for "
        "now");
  }
  const ItemBlock block = BlockOfRank(images.size(), 1, comm.rank(), comm.size());
  LocalizationCounts counts;
  std::vector<FrameLocalization> kept;  // the other ranks keep theirs for rank 0
  for (size_t i = block.begin; i < block.end; ++i) {
    FrameLocalization frame = LocalizeFrame(localizer, i, [&] { return ReadImage(images[i]); });
    counts.Add(frame);
    if (comm.rank() == 0) {
      if (options.on_frame) options.on_frame(frame);
    } else {
      kept.push_back(std::move(frame));
    }
    if (options.progress) options.progress(i + 1 - block.begin, block.size());
  }
  if (comm.size() == 1) return counts;
  const std::vector<std::string> parts = comm.Gather(FramesToBytes(kept));
  for (size_t r = 1; r < parts.size(); ++r) {
    for (const FrameLocalization& frame : FramesFromBytes(parts[r])) {
      counts.Add(frame);
      if (options.on_frame) options.on_frame(frame);
    }
  }
  return counts;
}

}  // namespace vprfilter
