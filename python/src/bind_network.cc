// The raw forward pass, as ONNX Runtime's InferenceSession.run (issue 22):
//   net = vprfilter.Network('model.onnx')          # or a card .json, or .prototxt with weights=
//   out = net.forward({net.input_name: x}, outputs=['descriptor', 'block1'])
//   out['block1']                                   # float32 numpy array, batch first
// x is float32 N x C x H x W, already preprocessed. Any layer can be asked for, not only the
// graph's outputs; outputs=None asks for the layers nothing else reads (net.output_names).

#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "bindings.h"
#include "facade_binding.h"
#include "model_source.h"
#include "numpy_convert.h"
#include "vprfilter/core/error.h"
#include "vprfilter/filtering/feature_map_filter.h"
#include "vprfilter/model/model.h"
#include "vprfilter/network/network.h"

namespace vprfilter::python {
namespace {

std::unique_ptr<Network> MakeNetwork(const py::object& model, int num_threads,
                                     const py::object& weights, const py::object& size,
                                     const std::string& precision) {
  const std::optional<std::string> path = PathArgument(model);
  if (!path) throw py::type_error("model: expected a path (.json card, .onnx or .prototxt)");
  if (num_threads < 0) {
    throw py::value_error("num_threads: expected 0 (the OpenMP default) or a positive count, got " +
                          std::to_string(num_threads));
  }
  // The loader the Describer uses: the same network, built at the card's or file's input size.
  const py::none none;
  const ModelSource source =
      MakeModelSource(*path, weights, size, none, none, none, none, none, none, false);
  const NetworkOptions options{.num_threads = num_threads,
                               .precision = ComputePrecisionFromString(precision)};
  py::gil_scoped_release release;
  return std::move(LoadModel(source, options).network);
}

// "N x 3 x 224 x 224".
std::string BatchShapeText(const Shape& per_image) {
  std::string text = "N";
  for (int64_t d : per_image) text += " x " + std::to_string(d);
  return text;
}

// Layers no other layer reads, in layer order: a model's final outputs.
std::vector<std::string> OutputNames(const Network& net) {
  std::set<std::string> read;
  for (const LayerDef& layer : net.def().layers)
    read.insert(layer.inputs.begin(), layer.inputs.end());
  std::vector<std::string> names;
  for (const LayerInfo& layer : net.Layers()) {
    if (layer.folded_into.empty() && layer.name != net.input_name() && !read.count(layer.name)) {
      names.push_back(layer.name);
    }
  }
  return names;
}

// The one fed array, checked against the network's input; the caller's dtype, rank and shape
// mistakes are TypeError / ValueError naming the input and the expected shape.
py::array_t<float, py::array::c_style> FedInput(const Network& net, const py::object& feeds) {
  const std::string& input = net.input_name();
  const std::string expected = BatchShapeText(net.input_shape());
  if (!py::isinstance<py::dict>(feeds)) {
    throw py::type_error("feeds: expected a dict {'" + input + "': float32 array " + expected +
                         "}, got " +
                         std::string(py::str(py::type::handle_of(feeds).attr("__name__"))));
  }
  const py::dict dict = feeds.cast<py::dict>();
  for (const auto& [key, value] : dict) {
    if (!py::isinstance<py::str>(key) || key.cast<std::string>() != input) {
      throw py::value_error("feeds: unknown input " + std::string(py::repr(key)) +
                            "; the network's only input is '" + input + "' (" + expected + ")");
    }
  }
  if (!dict.contains(input)) {
    throw py::value_error("feeds: no array for the network's input '" + input + "' (" + expected +
                          ")");
  }
  const std::string argument = "feeds['" + input + "']";
  const Shape per_image = net.input_shape();
  auto array = RequireFloat32(dict[input.c_str()], argument, static_cast<int>(per_image.size()) + 1,
                              expected);
  bool fits = array.shape(0) >= 1;
  for (size_t d = 0; fits && d < per_image.size(); ++d) {
    fits = array.shape(static_cast<py::ssize_t>(d) + 1) == per_image[d];
  }
  if (!fits) {
    throw py::value_error(argument + ": expected shape " + expected + " with N >= 1, got " +
                          ShapeText(array));
  }
  return array;
}

std::vector<std::string> RequestedOutputs(const Network& net, const py::object& outputs) {
  if (outputs.is_none()) return OutputNames(net);
  if (py::isinstance<py::str>(outputs)) {
    throw py::type_error("outputs: expected a list of layer names, got one str (pass ['" +
                         outputs.cast<std::string>() + "'])");
  }
  std::vector<std::string> names;
  try {
    names = outputs.cast<std::vector<std::string>>();
  } catch (const py::cast_error&) {
    throw py::type_error("outputs: expected a list of layer names, got " +
                         std::string(py::str(py::repr(outputs))));
  }
  if (names.empty()) throw py::value_error("outputs: expected at least one layer name");
  std::vector<std::string> unique;
  for (const std::string& name : names) {
    if (!net.HasLayer(name)) {
      throw Error("outputs: layer '" + name + "' is not in network '" + net.def().name +
                  "' (Network.layers lists its layers)");
    }
    net.OutputShape(name);  // Error naming the tensor to ask for if it was folded away
    if (std::find(unique.begin(), unique.end(), name) == unique.end()) unique.push_back(name);
  }
  return unique;
}

std::vector<ChannelZeroing> Zeroings(const py::object& filter) {
  if (filter.is_none()) return {};
  FeatureMapFilter f;
  if (py::isinstance<FeatureMapFilter>(filter)) {
    f = filter.cast<FeatureMapFilter>();
  } else if (const std::optional<std::string> path = PathArgument(filter)) {
    f = ReadFeatureMapFilter(*path);
  } else {
    throw py::type_error("filter: expected a path or a vprfilter.FeatureMapFilter");
  }
  return {ToChannelZeroing(f)};
}

py::dict Forward(Network& net, const py::object& feeds, const py::object& outputs,
                 const py::object& filter) {
  const auto array = FedInput(net, feeds);
  const std::vector<std::string> names = RequestedOutputs(net, outputs);
  const std::vector<ChannelZeroing> zeroings = Zeroings(filter);
  const Shape shape(array.shape(), array.shape() + array.ndim());
  const float* source = array.data();
  std::vector<Tensor> results;
  {
    py::gil_scoped_release release;
    const Tensor input(shape, std::vector<float>(source, source + NumElements(shape)));
    results = net.Forward(input, names, zeroings);
  }
  py::dict out;
  for (size_t i = 0; i < names.size(); ++i)
    out[names[i].c_str()] = TensorToNumpy(std::move(results[i]));
  return out;
}

py::tuple ShapeTuple(const Shape& shape) {
  py::tuple t(shape.size());
  for (size_t i = 0; i < shape.size(); ++i) t[i] = shape[i];
  return t;
}

}  // namespace

void BindNetwork(py::module_& m) {
  py::class_<LayerInfo>(m, "LayerInfo", "One addressable layer of a Network (Network.layers).")
      .def_readonly("name", &LayerInfo::name)
      .def_readonly("type", &LayerInfo::type, "The type as written in the model file")
      .def_property_readonly(
          "shape", [](const LayerInfo& l) { return ShapeTuple(l.shape); },
          "Output shape for one image, the batch dimension (1) first")
      .def_property_readonly(
          "folded_into",
          [](const LayerInfo& l) -> py::object {
            if (l.folded_into.empty()) return py::none();
            return py::str(l.folded_into);
          },
          "None, or the layer this one was folded into at load time (ask for that one)")
      .def("__repr__", [](const LayerInfo& l) {
        return "LayerInfo(name='" + l.name + "', type='" + l.type +
               "', shape=" + std::string(py::str(ShapeTuple(l.shape))) + ")";
      });

  py::class_<Network>(m, "Network",
                      "The engine itself: a model (card .json, .onnx, or .prototxt with "
                      "weights=) run on preprocessed float32 batches, any layer read out, as "
                      "ONNX Runtime's InferenceSession.run.")
      .def(py::init(&MakeNetwork), py::arg("model"), py::kw_only(), py::arg("num_threads") = 0,
           py::arg("weights") = py::none(), py::arg("size") = py::none(),
           py::arg("precision") = ToString(NetworkOptions{}.precision),
           "precision: 'f32' (the reference), 'bf16' (bfloat16 convolutions and matrix "
           "products on a CPU with AVX512_BF16) or 'f32-winograd' (3x3 convolutions by "
           "Winograd; NetworkOptions::precision)")
      .def("forward", &Forward, py::arg("feeds"), py::kw_only(), py::arg("outputs") = py::none(),
           py::arg("filter") = py::none(),
           "A dict layer name -> float32 array (batch first) for feeds {input_name: float32 "
           "N x C x H x W}. outputs: a list of layer names (any layer), None for "
           "output_names. filter: a FeatureMapFilter or its file, applied at its layer. The GIL "
           "is released while the network runs.")
      .def_property_readonly("name", [](const Network& n) { return n.def().name; })
      .def_property_readonly("input_name", &Network::input_name)
      .def_property_readonly(
          "input_shape", [](const Network& n) { return ShapeTuple(n.input_shape()); },
          "The input's shape for one image, without the batch: (C, H, W)")
      .def_property_readonly("layers", &Network::Layers,
                             "Every addressable layer, the input first, with its shape for one "
                             "image (batch dimension 1 included)")
      .def_property_readonly("output_names", &OutputNames,
                             "The layers no other layer reads, in layer order: what forward() "
                             "returns when outputs=None")
      .def_property_readonly("num_threads",
                             [](const Network& n) { return n.options().num_threads; })
      .def_property_readonly("precision",
                             [](const Network& n) { return ToString(n.options().precision); })
      .def("__repr__", [](const Network& n) {
        return "Network(name='" + n.def().name + "', input='" + n.input_name() + "' " +
               BatchShapeText(n.input_shape()) + ", " + std::to_string(n.Layers().size()) +
               " layers)";
      });
}

}  // namespace vprfilter::python
