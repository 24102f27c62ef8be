#include "vprfilter/model/model_card.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <set>

#include <nlohmann/json.hpp>

#include "vprfilter/core/error.h"
#include "vprfilter/core/json_file.h"
#include "vprfilter/core/paths.h"

namespace vprfilter {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// Reads fields of one JSON object with errors that name the card and the key path
// ("preprocessing.mean"), and rejects keys nobody read (typos would otherwise be ignored).
class Fields {
 public:
  Fields(const json& object, std::string card, std::string prefix)
      : object_(object), card_(std::move(card)), prefix_(std::move(prefix)) {}

  // `model card FILE: "prefix.key"`, how every error about `key` starts.
  std::string Name(const std::string& key) const {
    return "model card " + card_ + ": \"" + prefix_ + key + "\"";
  }
  [[noreturn]] void Fail(const std::string& key, const std::string& what) const {
    throw Error(Name(key) + " " + what);
  }
  const json* Find(const std::string& key) {
    known_.insert(key);
    const auto it = object_.find(key);
    return it == object_.end() ? nullptr : &*it;
  }
  const json& Require(const std::string& key, const std::string& what) {
    const json* v = Find(key);
    if (!v)
      throw Error("model card " + card_ + ": missing \"" + prefix_ + key + "\" (" + what + ")");
    return *v;
  }
  std::string String(const json& v, const std::string& key) const {
    if (!v.is_string()) Fail(key, "must be a string, got " + v.dump());
    return v.get<std::string>();
  }
  double Number(const json& v, const std::string& key) const {
    if (!v.is_number()) Fail(key, "must be a number, got " + v.dump());
    return v.get<double>();
  }
  int PositiveInt(const json& v, const std::string& key) const {
    if (!v.is_number_integer() || v.get<int64_t>() <= 0 || v.get<int64_t>() > 100000) {
      Fail(key, "must be a positive integer (pixels), got " + v.dump());
    }
    return v.get<int>();
  }
  // A number for all three channels, or an array of exactly three.
  std::vector<float> ThreeFloats(const json& v, const std::string& key) const {
    if (v.is_number()) return std::vector<float>(3, static_cast<float>(v.get<double>()));
    if (!v.is_array() || v.size() != 3) {
      Fail(key, "must be a number or an array of 3 numbers (one per network input channel), got " +
                    v.dump());
    }
    std::vector<float> out;
    for (const auto& x : v) out.push_back(static_cast<float>(Number(x, key)));
    return out;
  }
  void RejectUnknownKeys() const {
    for (auto it = object_.begin(); it != object_.end(); ++it) {
      if (!known_.count(it.key())) {
        std::string allowed;
        for (const auto& k : known_) {
          if (!allowed.empty()) allowed += ", ";
          allowed += k;
        }
        throw Error("model card " + card_ + ": unknown key \"" + prefix_ + it.key() +
                    "\" (allowed: " + allowed + ")");
      }
    }
  }

 private:
  const json& object_;
  std::string card_;
  std::string prefix_;
  std::set<std::string> known_;
};

// "${VPRFILTER_SHARED}" first, then relative paths against the card's folder (not the cwd, so a
// card works from anywhere).
std::string ResolvePath(const std::string& text, const std::string& card_path) {
  fs::path p(ExpandSharedDir(text));
  if (p.is_relative()) p = fs::path(card_path).parent_path() / p;
  return p.lexically_normal().string();
}

// `key` is the full key path for messages ("preprocessing.mean").
std::string RequireFile(const std::string& key, const std::string& text,
                        const std::string& card_path) {
  if (text.empty()) throw Error("model card " + card_path + ": \"" + key + "\" must not be empty");
  const std::string path = ResolvePath(text, card_path);
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) {
    throw Error("model card " + card_path + ": file " + path + " (\"" + key + "\": \"" + text +
                "\") does not exist");
  }
  return path;
}

PreprocessOptions ReadPreprocessing(const json& object, ModelFormat format,
                                    const std::string& card_path) {
  Fields f(object, card_path, "preprocessing.");
  PreprocessOptions o;
  o.width = f.PositiveInt(f.Require("width", "network input width in pixels"), "width");
  o.height = f.PositiveInt(f.Require("height", "network input height in pixels"), "height");

  // Defaults as for a bare model file (method.md section 1): BGR for Caffe, RGB for ONNX.
  o.channel_order = format == ModelFormat::kCaffe ? ChannelOrder::kBGR : ChannelOrder::kRGB;
  if (const json* v = f.Find("channel_order")) {
    o.channel_order =
        ChannelOrderFromString(f.String(*v, "channel_order"), f.Name("channel_order"));
  }

  if (const json* v = f.Find("mean")) {
    if (v->is_string()) {
      const std::string file = RequireFile("preprocessing.mean", v->get<std::string>(), card_path);
      try {
        o.mean = ReadChannelMeans(file);
      } catch (const Error& e) {
        throw Error("model card " + card_path + ": \"preprocessing.mean\": " + e.what());
      }
      if (o.mean.size() != 3) {
        f.Fail("mean", "file " + file + " gives " + std::to_string(o.mean.size()) +
                           " channel means (expected 3)");
      }
    } else {
      o.mean = f.ThreeFloats(*v, "mean");
    }
  }
  if (const json* v = f.Find("scale")) {
    const double s = f.Number(*v, "scale");
    if (!(s > 0) || !std::isfinite(s)) f.Fail("scale", "must be a positive number");
    o.scale = static_cast<float>(s);
  }
  if (const json* v = f.Find("std")) {
    o.std = f.ThreeFloats(*v, "std");
    for (float s : o.std) {
      if (!(s > 0) || !std::isfinite(s)) f.Fail("std", "values must be positive, got " + v->dump());
    }
  }
  if (const json* v = f.Find("resize")) {
    const std::string s = f.String(*v, "resize");
    if (s != "lanczos" && s != "linear" && s != "area") {
      f.Fail("resize", "must be \"lanczos\", \"linear\" or \"area\", got \"" + s + "\"");
    }
    o.resize = ParseResizeMethod(s);
  }
  if (const json* v = f.Find("crop")) {
    bool ok = v->is_array() && v->size() == 4;
    for (size_t i = 0; ok && i < 4; ++i) {
      ok = (*v)[i].is_number_integer() && (*v)[i].get<int64_t>() >= 0 &&
           (*v)[i].get<int64_t>() <= 100000;
    }
    if (!ok) {
      f.Fail("crop",
             "must be [top, bottom, left, right], 4 non-negative pixel counts, got " + v->dump());
    }
    o.crop = Crop{(*v)[0].get<int>(), (*v)[1].get<int>(), (*v)[2].get<int>(), (*v)[3].get<int>()};
  }
  f.RejectUnknownKeys();
  return o;
}

// "token_layout": {"prefix_tokens": P, "patch_size": S}, both required integers (P >= 0, S >= 1).
TokenLayout ReadTokenLayout(const json& object, const std::string& card_path) {
  Fields f(object, card_path, "token_layout.");
  auto integer = [&](const std::string& key, const std::string& what, int64_t min) {
    const json& v = f.Require(key, what);
    if (!v.is_number_integer() || v.get<int64_t>() < min || v.get<int64_t>() > 100000) {
      f.Fail(key, "must be an integer in [" + std::to_string(min) + ", 100000] (" + what +
                      "), got " + v.dump());
    }
    return v.get<int64_t>();
  };
  TokenLayout t;
  t.prefix_tokens =
      integer("prefix_tokens", "tokens before the patch tokens: class and register tokens", 0);
  t.patch_size = integer("patch_size", "pixels per side of a patch", 1);
  f.RejectUnknownKeys();
  return t;
}

}  // namespace

bool IsModelCard(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext == ".json";
}

ModelCard ReadModelCard(const std::string& path) {
  json doc = ReadJsonObject(path, "model card");

  ModelCard card;
  card.card_path = path;
  Fields f(doc, path, "");
  card.name = f.String(f.Require("name", "a short model name"), "name");
  if (card.name.empty()) f.Fail("name", "must not be empty");

  card.format = ModelFormatFromString(
      f.String(f.Require("format", "\"caffe\" or \"onnx\""), "format"), f.Name("format"));

  card.model_path = RequireFile(
      "model", f.String(f.Require("model", "the .prototxt or .onnx file"), "model"), path);

  const json* weights = f.Find("weights");
  if (card.format == ModelFormat::kCaffe) {
    if (!weights) {
      throw Error("model card " + path +
                  ": missing \"weights\" (the .caffemodel file, or null if the user supplies it)");
    }
    if (!weights->is_null()) {
      card.weights_path = RequireFile("weights", f.String(*weights, "weights"), path);
    }
  } else if (weights && !weights->is_null()) {
    f.Fail("weights", "must be null or absent for an ONNX model (the .onnx file holds them)");
  }
  if (const json* v = f.Find("weights_hint")) card.weights_hint = f.String(*v, "weights_hint");
  if (const json* v = f.Find("notes")) card.notes = f.String(*v, "notes");

  const json& pre = f.Require("preprocessing", "an object with at least width and height");
  if (!pre.is_object()) f.Fail("preprocessing", "must be an object, got " + pre.dump());
  card.preprocessing = ReadPreprocessing(pre, card.format, path);
  if (const json* v = f.Find("token_layout")) {
    if (!v->is_object()) {
      f.Fail("token_layout",
             "must be an object {\"prefix_tokens\": P, \"patch_size\": S}, got " + v->dump());
    }
    card.token_layout = ReadTokenLayout(*v, path);
    const int64_t patch = card.token_layout.patch_size;
    if (card.preprocessing.width < patch || card.preprocessing.height < patch) {
      f.Fail("token_layout", "patch_size " + std::to_string(patch) + " is larger than the input " +
                                 std::to_string(card.preprocessing.width) + "x" +
                                 std::to_string(card.preprocessing.height));
    }
  }
  f.RejectUnknownKeys();
  return card;
}

std::string ResolveWeights(const ModelCard& card, const std::string& override_path) {
  if (card.format == ModelFormat::kOnnx) {
    if (!override_path.empty()) {
      throw Error("ModelSource::weights " + override_path + ": model card " + card.card_path +
                  " is an ONNX model, whose weights are inside " + card.model_path);
    }
    return "";
  }
  const std::string chosen = override_path.empty() ? card.weights_path : override_path;
  if (chosen.empty()) {
    std::string message = "model card " + card.card_path + " (" + card.name +
                          ") has no weights: give them (FILE.caffemodel) in ModelSource::weights";
    if (!card.weights_hint.empty()) message += " (" + card.weights_hint + ")";
    throw Error(message);
  }
  std::error_code ec;
  if (!fs::is_regular_file(chosen, ec)) {
    throw Error((override_path.empty() ? "model card " + card.card_path + ": weights file "
                                       : std::string("ModelSource::weights: file ")) +
                chosen + " does not exist");
  }
  return chosen;
}

}  // namespace vprfilter
