#include <pybind11/stl.h>

#include "bindings.h"
#include "numpy_convert.h"
#include "vprfilter/core/paths.h"
#include "vprfilter/descriptors/descriptor_store.h"
#include "vprfilter/filtering/feature_map_filter.h"
#include "vprfilter/importers/caffe_importer.h"
#include "vprfilter/network/random_weights.h"
#include "vprfilter/preprocessing/image_folder.h"

namespace vprfilter::python {

void BindCore(py::module_& m) {
  m.attr("__version__") = ToolkitVersion();

  py::class_<FeatureMapFilter>(m, "FeatureMapFilter",
                               "A feature map filter: the channels `removed_channels` of layer "
                               "`filter_layer` are zeroed (docs/filter_format.md).")
      .def(py::init([](std::string filter_layer, std::vector<int64_t> removed_channels,
                       const py::object& extra) {
             FeatureMapFilter filter;
             filter.filter_layer = std::move(filter_layer);
             filter.removed_channels = std::move(removed_channels);
             if (!extra.is_none()) {
               filter.extra = PythonToJson(extra, "extra");
               if (!filter.extra.is_object()) throw py::type_error("extra: expected a dict");
             }
             return filter;
           }),
           py::arg("filter_layer"), py::arg("removed_channels"), py::arg("extra") = py::none())
      .def_readwrite("filter_layer", &FeatureMapFilter::filter_layer)
      .def_readwrite("removed_channels", &FeatureMapFilter::removed_channels)
      .def_readwrite("channel_weights", &FeatureMapFilter::channel_weights,
                     "A soft filter's weight per channel (empty list: a hard filter)")
      .def_property(
          "extra", [](const FeatureMapFilter& f) { return JsonToPython(f.extra); },
          [](FeatureMapFilter& f, const py::object& extra) {
            nlohmann::json value = PythonToJson(extra, "extra");
            if (!value.is_object()) throw py::type_error("extra: expected a dict");
            f.extra = std::move(value);
          },
          "Every other key of the file (calibration provenance, votes, ...), as a dict (a copy)")
      .def(
          "to_dict", [](const FeatureMapFilter& f) { return JsonToPython(FilterToJson(f)); },
          "The filter file's JSON object")
      .def(
          "save",
          [](const FeatureMapFilter& f, const std::string& path) {
            WriteFeatureMapFilter(path, f);
          },
          py::arg("path"), "Writes the filter file (pretty-printed JSON, atomically)")
      .def("__repr__", [](const FeatureMapFilter& f) {
        return "FeatureMapFilter(filter_layer='" + f.filter_layer + "', " +
               std::to_string(f.removed_channels.size()) + " removed channels)";
      });

  m.def("load_filter", &ReadFeatureMapFilter, py::arg("path"),
        "Reads a filter file (docs/filter_format.md); vprfilter.Error naming the file and field "
        "when it is malformed.");

  m.def("list_images", &ListImages, py::arg("folder"),
        "The image files (.jpg .jpeg .png .bmp) of a folder as full paths, in the natural order "
        "in which every command reads a folder (Image2 before Image10); vprfilter.Error for a "
        "missing or empty folder.");

  m.def(
      "load_descriptors",
      [](const std::string& manifest, bool verify_checksums, bool shards) -> py::object {
        auto store = std::make_shared<DescriptorStore>(
            DescriptorStore::Open(manifest, {.verify_checksums = verify_checksums}));
        if (!shards) return TensorToNumpy(store->ReadAll());
        const py::ssize_t dim = store->dim();
        py::list arrays;
        for (const DescriptorShard& s : store->shards()) {
          if (s.rows == 0) {
            arrays.append(py::array_t<float>(std::vector<py::ssize_t>{0, dim}));
            continue;
          }
          // Each view keeps the store, hence its mapping, alive.
          py::capsule owner(new std::shared_ptr<DescriptorStore>(store), [](void* p) {
            delete static_cast<std::shared_ptr<DescriptorStore>*>(p);
          });
          py::array_t<float> view({static_cast<py::ssize_t>(s.rows), dim},
                                  {dim * static_cast<py::ssize_t>(sizeof(float)),
                                   static_cast<py::ssize_t>(sizeof(float))},
                                  s.data, owner);
          view.attr("setflags")(py::arg("write") = false);  // the mapping is read-only
          arrays.append(view);
        }
        return arrays;
      },
      py::arg("manifest"), py::arg("verify_checksums") = false, py::arg("shards") = false,
      "The descriptors of a descriptor store manifest (`describe --shard`, docs/formats.md): an "
      "N x D float32 array (a copy), or with shards=True the list of its shards as read-only "
      "arrays on the memory-mapped files (no copy). verify_checksums also compares each shard's "
      "SHA-256. vprfilter.Error naming the file for a missing, mismatched or truncated shard.");

  m.def(
      "write_random_caffe_model",
      [](const std::string& prototxt, const std::string& caffemodel, uint64_t seed) {
        py::gil_scoped_release release;
        NetworkDef def = ImportCaffePrototxt(prototxt);
        FillRandomWeights(def, seed);
        WriteCaffeModel(def, caffemodel);
      },
      py::arg("prototxt"), py::arg("caffemodel"), py::arg("seed") = 1,
      "Writes random weights (FillRandomWeights with `seed`) for a Caffe deploy prototxt into a "
      ".caffemodel: tiny test models without downloads.");
}

}  // namespace vprfilter::python
