#include <fmt/format.h>

#include "commands.h"
#include "model_options.h"
#include "vprfilter/network/non_finite_weights.h"

namespace vprfilter::cli {
namespace {

std::string PerImageShape(const Shape& shape) {
  return ShapeToString(Shape(shape.begin() + 1, shape.end()));
}

}  // namespace

void RegisterInfo(CLI::App& app) {
  auto* command = app.add_subcommand(
      "info", "List every addressable layer of a model: name, type, output shape for one image");
  auto flags = std::make_shared<ModelFlags>();
  auto positional = std::make_shared<std::string>();
  command->add_option("MODEL", *positional, "Model card, .onnx, or .prototxt (with --weights)");
  AddModelFlags(*command, *flags);
  command->get_option("--model")->required(false);
  command->callback([flags, positional]() {
    if (!positional->empty()) flags->model = *positional;
    const Model model = LoadModel(flags->ToSource());
    const auto layers = model.network->Layers();
    fmt::print("model {} ({})\n", model.name, ModelFormatName(model.network->def().source_format));
    fmt::print("preprocessing: {}\n", model.preprocessing.Describe());
    size_t width = 5;
    for (const auto& l : layers) width = std::max(width, l.name.size());
    fmt::print("{:<{}}  {:<18}  {}\n", "layer", width, "type", "output (C x H x W)");
    for (const auto& l : layers) {
      std::string line =
          fmt::format("{:<{}}  {:<18}  {}", l.name, width, l.type, PerImageShape(l.shape));
      if (!l.folded_into.empty()) line += "  (folded into " + l.folded_into + ")";
      fmt::print("{}\n", line);
    }
    // A NaN or Inf weight makes every output it reaches NaN; calibration refuses such a model.
    const auto non_finite = FindNonFiniteWeights(model.network->def());
    if (non_finite.empty()) {
      fmt::print("weights: all finite\n");
    } else {
      fmt::print(
          "weights: {} blob(s) with non-finite values (NaN or Inf; calibration refuses "
          "this model):\n",
          non_finite.size());
      for (const auto& blob : non_finite) fmt::print("  {}\n", DescribeNonFiniteBlob(blob));
    }
  });
}

}  // namespace vprfilter::cli
