#include "vprfilter/descriptors/descriptor_cache.h"

#include <openssl/evp.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <optional>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "vprfilter/core/atomic_file.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/core/paths.h"
#include "vprfilter/descriptors/descriptor.h"

// On-disk layout (docs/formats.md, "Descriptor cache"):
//   DIR/v1-<sha256 of the experiment key>/key.txt          the key in clear, for people
//   DIR/v1-<sha256 of the experiment key>/<sha256 of "absolute path|size|mtime ns">.npy   1 x D
// One small file per image, written atomically (WriteNpy), so concurrent runs never see a
// half-written entry and the last writer of identical content simply wins.

namespace vprfilter {
namespace {

namespace fs = std::filesystem;

std::string Sha256OfString(const std::string& text) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  if (EVP_Digest(text.data(), text.size(), digest, &length, EVP_sha256(), nullptr) != 1) {
    throw Error("descriptor cache: SHA-256 failed");
  }
  std::string hex;
  for (unsigned int i = 0; i < length; ++i) hex += fmt::format("{:02x}", digest[i]);
  return hex;
}

// Everything but the image that determines a descriptor.
std::string ExperimentKey(const std::string& model_key, const PreprocessOptions& preprocessing,
                          const DescribeImagesOptions& options, int64_t length,
                          ComputePrecision precision) {
  // (fmt instead of string appends: GCC 12 warns falsely (-Wrestrict) on the appends.)
  std::string filter;
  for (size_t i = 0; i < options.zeroings.size(); ++i) {
    std::vector<int64_t> channels = options.zeroings[i].channels;
    std::sort(channels.begin(), channels.end());
    channels.erase(std::unique(channels.begin(), channels.end()), channels.end());
    filter = fmt::format("{}{}{}:{}", filter, i ? ";" : "", options.zeroings[i].layer,
                         fmt::join(channels, ","));
    // Only when set, so that the keys of entries written before token filters existed stay.
    if (options.zeroings[i].kept_tokens > 0) {
      filter = fmt::format("{}/kept_tokens={}", filter, options.zeroings[i].kept_tokens);
    }
    // A soft filter's weights, exactly (their decimal forms round-trip the floats); only when
    // set, so that the keys of hard filters stay.
    if (!options.zeroings[i].scales.empty()) {
      filter = fmt::format("{}/scales={}", filter, fmt::join(options.zeroings[i].scales, ","));
    }
  }
  std::string key = fmt::format("vprfilter descriptor cache v1\nweights={}\nlayer={}\nfilter={}",
                                model_key, options.layer, filter);
  key +=
      "\npreprocessing=" + preprocessing.Describe() + "\nlength=" + std::to_string(length) + "\n";
  if (options.token_layout.IsTokenModel()) key += options.token_layout.Describe() + "\n";
  // bf16 descriptors differ from f32 ones; f32 keys stay those written before precision existed.
  if (precision != ComputePrecision::kFloat32)
    key += fmt::format("precision={}\n", ToString(precision));
  return key;
}

// "absolute path|size|mtime ns", or nothing when the file cannot be stat'ed (then it is not
// cached and DescribeImages reports the error as without a cache).
std::optional<std::string> ImageKey(const std::string& image) {
  std::error_code ec;
  const fs::path path = fs::absolute(image, ec).lexically_normal();
  if (ec) return std::nullopt;
  const auto size = fs::file_size(path, ec);
  if (ec) return std::nullopt;
  const auto mtime = fs::last_write_time(path, ec);
  if (ec) return std::nullopt;
  const auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(mtime.time_since_epoch());
  return path.string() + "|" + std::to_string(size) + "|" + std::to_string(ns.count());
}

bool IsInside(const fs::path& inner, const fs::path& outer) {
  auto i = inner.begin();
  for (auto o = outer.begin(); o != outer.end(); ++o, ++i) {
    if (o->empty() && std::next(o) == outer.end()) break;  // trailing separator
    if (i == inner.end() || *i != *o) return false;
  }
  return true;
}

fs::path Resolve(const fs::path& path) {
  std::error_code ec;
  fs::path resolved = fs::weakly_canonical(fs::absolute(path), ec);
  return ec ? fs::absolute(path).lexically_normal() : resolved;
}

// Error naming both folders when `dir` is the shared data folder or below it.
void RefuseSharedDir(const fs::path& dir) {
  const fs::path shared = Resolve(SharedDataDir());
  if (IsInside(Resolve(dir), shared)) {
    throw Error("descriptor cache directory " + dir.string() +
                " is inside the shared data folder " + shared.string() +
                ", which is never written to; choose another DescriptorCacheOptions::dir");
  }
}

// The cached 1 x `length` row, or nothing (absent; corrupt: warning, recomputed and overwritten).
std::optional<Tensor> ReadEntry(const fs::path& file, int64_t length,
                                const WarningCallback& warning) {
  std::error_code ec;
  if (!fs::exists(file, ec)) return std::nullopt;
  try {
    Tensor row = ReadNpy(file.string());
    if (row.shape().size() == 2 && row.dim(0) == 1 && row.dim(1) == length) return row;
    Warn(warning, fmt::format("ignoring descriptor cache entry {} (wrong shape); recomputing",
                              file.string()));
  } catch (const Error& e) {
    Warn(warning, fmt::format("ignoring corrupt descriptor cache entry {} ({}); recomputing",
                              file.string(), e.what()));
  }
  return std::nullopt;
}

// Stores row `index` of `descriptors`; a failure to write is a warning, never an error.
bool WriteEntry(const fs::path& file, const Tensor& descriptors, int64_t index,
                const WarningCallback& warning) {
  const int64_t length = descriptors.dim(1);
  Tensor row({1, length});
  std::memcpy(row.data(), descriptors.data() + index * length, sizeof(float) * length);
  try {
    WriteNpy(file.string(), row);
    return true;
  } catch (const std::exception& e) {
    Warn(warning,
         fmt::format("cannot write descriptor cache entry {} ({})", file.string(), e.what()));
    return false;
  }
}

void WriteKeyFile(const fs::path& folder, const std::string& key) {
  std::error_code ec;
  if (fs::exists(folder / "key.txt", ec)) return;
  try {
    WriteFileAtomically((folder / "key.txt").string(), key);
  } catch (const std::exception&) {
    // Informational only; the entries do not depend on it.
  }
}

}  // namespace

std::string DefaultDescriptorCacheDir() {
  const char* xdg = std::getenv("XDG_CACHE_HOME");
  if (xdg && *xdg && fs::path(xdg).is_absolute()) return (fs::path(xdg) / "vprfilter").string();
  const char* home = std::getenv("HOME");
  if (home && *home) return (fs::path(home) / ".cache" / "vprfilter").string();
  return "";
}

Tensor DescribeImagesCached(Network& network, const PreprocessOptions& preprocessing,
                            const std::vector<std::string>& images,
                            const DescribeImagesOptions& options, const std::string& model_key,
                            const DescriptorCacheOptions& cache, const ProgressCallback& progress) {
  if (!cache.enabled) return DescribeImages(network, preprocessing, images, options, progress);
  const fs::path dir =
      cache.dir.empty() ? fs::path(DefaultDescriptorCacheDir()) : fs::path(cache.dir);
  if (dir.empty() || model_key.empty()) {
    Warn(cache.warning,
         fmt::format("descriptor cache not used ({})",
                     dir.empty() ? "no DescriptorCacheOptions::dir, XDG_CACHE_HOME or HOME"
                                 : "model weights unknown"));
    return DescribeImages(network, preprocessing, images, options, progress);
  }
  RefuseSharedDir(dir);
  options.Check();
  if (images.empty()) throw Error("no images to describe");
  const int64_t length =
      DescriptorLength(network.OutputShape(options.layer),
                       DescriptorTokenGrid(network, options.layer, options.token_layout));
  const std::string key =
      ExperimentKey(model_key, preprocessing, options, length, network.options().precision);
  const fs::path folder = dir / ("v1-" + Sha256OfString(key));

  Tensor descriptors({static_cast<int64_t>(images.size()), length});
  std::vector<std::optional<std::string>> image_keys(images.size());
  std::vector<size_t> missing;
  for (size_t i = 0; i < images.size(); ++i) {
    image_keys[i] = ImageKey(images[i]);
    std::optional<Tensor> row;
    if (image_keys[i])
      row = ReadEntry(folder / (Sha256OfString(*image_keys[i]) + ".npy"), length, cache.warning);
    if (row) {
      std::memcpy(descriptors.data() + i * length, row->data(), sizeof(float) * length);
    } else {
      missing.push_back(i);
    }
  }
  const size_t hits = images.size() - missing.size();
  if (missing.empty()) {
    if (progress) progress(images.size());
    return descriptors;
  }
  if (hits > 0 && progress) progress(hits);

  std::vector<std::string> paths;
  for (size_t i : missing) paths.push_back(images[i]);
  const Tensor fresh = DescribeImages(network, preprocessing, paths, options, [&](size_t done) {
    if (progress) progress(hits + done);
  });
  std::error_code ec;
  fs::create_directories(folder, ec);
  if (ec) {
    Warn(cache.warning, fmt::format("cannot create descriptor cache folder {} ({})",
                                    folder.string(), ec.message()));
  } else {
    WriteKeyFile(folder, key);
  }
  for (size_t m = 0; m < missing.size(); ++m) {
    const size_t i = missing[m];
    std::memcpy(descriptors.data() + i * length, fresh.data() + m * length, sizeof(float) * length);
    // Stored only when the file did not change while it was being described.
    if (ec || !image_keys[i] || ImageKey(images[i]) != image_keys[i]) continue;
    if (!WriteEntry(folder / (Sha256OfString(*image_keys[i]) + ".npy"), fresh, m, cache.warning)) {
      break;
    }
  }
  return descriptors;
}

}  // namespace vprfilter
