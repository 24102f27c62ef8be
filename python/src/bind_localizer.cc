// vprfilter.Localizer: online place recognition of frames (paths, arrays or descriptors) against
// a PlaceDatabase. Every result is the dict `vprfilter localize` writes as a JSON line.

#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <memory>
#include <optional>

#include "bindings.h"
#include "facade_binding.h"
#include "numpy_convert.h"
#include "options_binding.h"
#include "vprfilter/facade/localizer.h"

namespace vprfilter::python {
namespace {

// Old keywords of Localizer(...) (before 0.2): top_k is LocalizerOptions' k now.
const DeprecatedKeywords kDeprecated = {{"top_k", "k"}};

py::list ToList(const std::vector<Localization>& all, const PlaceDatabase& database) {
  py::list list;
  for (const Localization& l : all)
    list.append(OrderedJsonToPython(LocalizationToJson(l, database)));
  return list;
}

// The frames of a uint8 N x H x W x 3 array as images viewing its memory.
std::vector<cv::Mat> FrameViews(const py::array_t<uint8_t, py::array::c_style>& pixels) {
  std::vector<cv::Mat> mats;
  const auto h = static_cast<int>(pixels.shape(1)), w = static_cast<int>(pixels.shape(2));
  for (py::ssize_t i = 0; i < pixels.shape(0); ++i) {
    mats.emplace_back(h, w, CV_8UC3, const_cast<uint8_t*>(pixels.data()) + i * pixels.strides(0));
  }
  return mats;
}

}  // namespace

void BindLocalizer(py::module_& m) {
  py::class_<Localizer, std::shared_ptr<Localizer>>(
      m, "Localizer",
      "Online place recognition of frames against a PlaceDatabase with the Describer that made "
      "it. Each result is the dict `vprfilter localize` writes per frame: best, best_name, "
      "distance, quality, accepted, top (a list of {index, name, distance}, nearest first) and, "
      "in sequence mode, sequence.")
      .def(
          py::init([](std::shared_ptr<Describer> describer, std::shared_ptr<PlaceDatabase> database,
                      const py::object& options, const py::kwargs& keywords) {
            LocalizerOptions o =
                OptionsFrom<LocalizerOptions>(options, keywords, "Localizer", kDeprecated);
            py::gil_scoped_release release;
            return std::make_shared<Localizer>(std::move(describer), std::move(database),
                                               std::move(o));
          }),
          py::arg("describer"), py::arg("database"), py::arg("options") = py::none(),
          "options: a LocalizerOptions; its fields are also keywords (k, window, min_quality, "
          "sequence, nprobe, ...), over options or the defaults. sequence: a dict of sequence "
          "options (match_sequences' keywords; {} for the defaults) enables the causal "
          "sequence mode: every result gains a 'sequence' dict, the frame's match as the end of "
          "a sequence with the frames localized before it. top_k= is a deprecated alias of k=.")
      .def_static(
          "open",
          [](const std::string& path, const py::object& options, const std::string& model,
             const std::string& weights, int threads, const py::kwargs& keywords) {
            LocalizerOptions o =
                OptionsFrom<LocalizerOptions>(options, keywords, "Localizer.open", kDeprecated);
            DescriberOverrides overrides;
            overrides.model = model;
            overrides.weights = weights;
            overrides.num_threads = threads;
            overrides.warning = PythonWarning();
            py::gil_scoped_release release;
            return std::make_shared<Localizer>(Localizer::Open(path, std::move(o), overrides));
          },
          py::arg("path"), py::arg("options") = py::none(), py::kw_only(),
          py::arg("model") = DescriberOverrides{}.model,
          py::arg("weights") = DescriberOverrides{}.weights,
          py::arg("threads") = DescriberOverrides{}.num_threads,
          "Opens a saved PlaceDatabase with the Describer it records (as `vprfilter localize "
          "--database`). model= / weights=: where its model files are now, if they moved (the "
          "same network: checked). Options and keywords as Localizer(...).")
      .def_property_readonly(
          "options", [](const Localizer& l) { return LocalizerOptions(l.options()); },
          "A copy of the LocalizerOptions in use (changing it changes nothing)")
      .def("reset_sequence", &Localizer::ResetSequence,
           "Sequence mode: forget the frames so far (the next one starts a new stream).")
      .def(
          "localize",
          [](const Localizer& l, const py::object& frame, bool rgb,
             const std::optional<std::string>& format) {
            Localization result;
            if (const std::optional<std::string> path = PathArgument(frame)) {
              if (rgb || format) {
                throw py::value_error("rgb/format apply to arrays only: image files are BGR");
              }
              py::gil_scoped_release release;
              result = l.LocalizeFile(*path);
            } else {
              const auto pixels = RequireImages(frame, "frame", 3);
              const cv::Mat mat(static_cast<int>(pixels.shape(0)),
                                static_cast<int>(pixels.shape(1)), CV_8UC3,
                                const_cast<uint8_t*>(pixels.data()));
              const PixelFormat pixel_format = FormatArgument(rgb, format);
              py::gil_scoped_release release;
              result = l.Localize(mat, pixel_format);
            }
            return OrderedJsonToPython(LocalizationToJson(result, l.database()));
          },
          py::arg("frame"), py::kw_only(), py::arg("rgb") = false, py::arg("format") = py::none(),
          "One frame (an image path or a uint8 H x W x 3 array, BGR unless rgb=True): the dict "
          "`vprfilter localize` writes for it.")
      .def(
          "localize_batch",
          [](const Localizer& l, const py::object& frames, bool rgb,
             const std::optional<std::string>& format) {
            std::vector<Localization> results;
            if (IsPathList(frames, "frames")) {
              if (rgb || format) {
                throw py::value_error("rgb/format apply to arrays only: image files are BGR");
              }
              const std::vector<std::string> paths = PathList(frames, "frames");
              py::gil_scoped_release release;
              results = l.LocalizeFiles(paths);
            } else {
              const auto pixels = RequireImages(frames, "frames", 4);
              const PixelFormat pixel_format = FormatArgument(rgb, format);
              const std::vector<cv::Mat> mats = FrameViews(pixels);
              py::gil_scoped_release release;
              results = l.LocalizeBatch(mats, pixel_format);
            }
            return ToList(results, l.database());
          },
          py::arg("frames"), py::kw_only(), py::arg("rgb") = false, py::arg("format") = py::none(),
          "Several frames in one forward pass per batch: a list of image paths (as describe "
          "takes) or a uint8 N x H x W x 3 array. A list of localize's dicts.")
      .def(
          "localize_descriptors",
          [](const Localizer& l, const py::object& descriptors) {
            const auto d = RequireFloat32(descriptors, "descriptors", 2, "N x D");
            if (d.shape(1) != l.database().dim()) {
              throw py::value_error("descriptors: expected " + std::to_string(l.database().dim()) +
                                    " columns (the database's dim), got shape " + ShapeText(d));
            }
            std::vector<Localization> results;
            {
              py::gil_scoped_release release;
              results = l.LocalizeDescriptors(d.data(), d.shape(0));
            }
            return ToList(results, l.database());
          },
          py::arg("descriptors"),
          "Frames described already (N x D float32): a list of localize's dicts.");
}

}  // namespace vprfilter::python
