#include "vprfilter/model/model_identity.h"

#include <openssl/evp.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>

#include <fmt/format.h>

#include "vprfilter/core/error.h"

namespace vprfilter {
namespace {

using nlohmann::json;

std::string BaseName(const std::string& path) {
  return std::filesystem::path(path).filename().string();
}

bool IsOnnx(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext == ".onnx";
}

std::string RequireString(const json& doc, const char* key, const std::string& where) {
  const auto it = doc.find(key);
  if (it == doc.end() || !it->is_string()) {
    throw Error(where + ": \"" + key + "\" must be a string");
  }
  return it->get<std::string>();
}

// "hybridnet (weights hybridnet.caffemodel, SHA-256 1a2b...)"
std::string Describe(const ModelIdentity& identity) {
  for (const ModelFile& file : identity.files) {
    if (file.role == ModelFileRole::kWeights) {
      return fmt::format("'{}' (weights {}, SHA-256 {})", identity.name, file.file_name,
                         file.sha256);
    }
  }
  return "'" + identity.name + "'";
}

}  // namespace

std::string Sha256OfFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error("cannot open " + path + " to hash it: " + std::strerror(errno));
  std::unique_ptr<EVP_MD_CTX, decltype(&EVP_MD_CTX_free)> context(EVP_MD_CTX_new(),
                                                                  &EVP_MD_CTX_free);
  if (!context || EVP_DigestInit_ex(context.get(), EVP_sha256(), nullptr) != 1) {
    throw Error("OpenSSL could not start a SHA-256 digest");
  }
  // 1 MiB chunks: constant memory for weights of any size, few system calls.
  std::vector<char> buffer(1 << 20);
  while (in) {
    in.read(buffer.data(), static_cast<std::streamsize>(buffer.size()));
    const std::streamsize got = in.gcount();
    if (got > 0 && EVP_DigestUpdate(context.get(), buffer.data(), static_cast<size_t>(got)) != 1) {
      throw Error("OpenSSL SHA-256 failed while hashing " + path);
    }
  }
  if (in.bad()) throw Error("read error while hashing " + path);
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  if (EVP_DigestFinal_ex(context.get(), digest, &length) != 1) {
    throw Error("OpenSSL SHA-256 failed while hashing " + path);
  }
  std::string hex;
  for (unsigned int i = 0; i < length; ++i) hex += fmt::format("{:02x}", digest[i]);
  return hex;
}

ModelIdentity IdentifyModel(const Model& model) {
  ModelIdentity identity;
  identity.name = model.name;
  // Model::files is {prototxt, caffemodel} for Caffe and {file.onnx} for ONNX: only a Caffe
  // prototxt is architecture without weights.
  for (size_t i = 0; i < model.files.size(); ++i) {
    const std::string& path = model.files[i];
    const bool weights = i > 0 || IsOnnx(path);
    identity.files.push_back({BaseName(path), Sha256OfFile(path),
                              weights ? ModelFileRole::kWeights : ModelFileRole::kModel});
  }
  return identity;
}

json ModelIdentityToJson(const ModelIdentity& identity) {
  json files = json::array();
  for (const ModelFile& file : identity.files) {
    files.push_back(
        {{"file_name", file.file_name}, {"sha256", file.sha256}, {"role", ToString(file.role)}});
  }
  return {{"name", identity.name}, {"files", files}};
}

ModelIdentity ModelIdentityFromJson(const json& doc, const std::string& where) {
  if (!doc.is_object()) throw Error(where + ": \"model\" must be an object");
  ModelIdentity identity;
  identity.name = RequireString(doc, "name", where + ": \"model\"");
  const auto files = doc.find("files");
  if (files == doc.end() || !files->is_array()) {
    throw Error(where + ": \"model\".\"files\" must be an array of {file_name, sha256, role}");
  }
  for (size_t i = 0; i < files->size(); ++i) {
    const json& entry = (*files)[i];
    const std::string at = where + ": \"model\".\"files\"[" + std::to_string(i) + "]";
    if (!entry.is_object()) throw Error(at + " must be an object");
    const std::string role = RequireString(entry, "role", at);
    ModelFile file{RequireString(entry, "file_name", at), RequireString(entry, "sha256", at),
                   ModelFileRole::kWeights};
    try {
      file.role = ModelFileRoleFromString(role);
    } catch (const Error& e) {
      throw Error(at + ": \"role\": " + e.what());
    }
    identity.files.push_back(std::move(file));
  }
  return identity;
}

const char* ToString(ModelFileRole role) {
  return role == ModelFileRole::kModel ? "model" : "weights";
}

ModelFileRole ModelFileRoleFromString(const std::string& text) {
  if (text == "model") return ModelFileRole::kModel;
  if (text == "weights") return ModelFileRole::kWeights;
  throw Error("model file role \"" + text + "\": expected \"model\" or \"weights\"");
}

std::string WeightsSha256(const ModelIdentity& identity) {
  for (const ModelFile& file : identity.files) {
    if (file.role == ModelFileRole::kWeights) return file.sha256;
  }
  return "";
}

void CheckFilterMatchesModel(const FeatureMapFilter& filter, const ModelIdentity& model,
                             const FilterModelCheck& check, const std::string& filter_path) {
  const auto recorded = filter.extra.find("model");
  if (recorded == filter.extra.end()) return;
  const std::string where = filter_path.empty() ? "filter" : "filter file " + filter_path;
  const ModelIdentity expected = ModelIdentityFromJson(*recorded, where);
  const std::string expected_sha = WeightsSha256(expected);
  if (expected_sha.empty() || expected_sha == WeightsSha256(model)) return;
  const std::string message = where + " was calibrated for model " + Describe(expected) +
                              ", but the loaded model is " + Describe(model);
  if (!check.force) throw Error(message + "; set FilterModelCheck::force to use it anyway");
  Warn(check.warning, message + " (FilterModelCheck::force: using it anyway)");
}

void CheckFilterMatchesModel(const FeatureMapFilter& filter, const Model& model,
                             const FilterModelCheck& check, const std::string& filter_path) {
  if (!filter.extra.contains("model")) return;
  CheckFilterMatchesModel(filter, IdentifyModel(model), check, filter_path);
}

std::string ModelIdentityKey(const ModelIdentity& identity) {
  std::string key;
  for (const ModelFile& f : identity.files) {
    if (!key.empty()) key += '|';
    key += std::string(ToString(f.role)) + ':' + f.sha256;
  }
  return key;
}

}  // namespace vprfilter
