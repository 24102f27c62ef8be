#include "vprfilter/calibration/mat_filter_import.h"

#include <fmt/format.h>

#include <matio.h>

#include <cmath>
#include <filesystem>
#include <memory>
#include <vector>

#include "core/mat_file_check.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/paths.h"

namespace vprfilter {
namespace {

using nlohmann::json;

// A real, dense, 2-D numeric MATLAB array converted to double, column-major as in the file.
struct Matrix {
  size_t rows = 0, cols = 0;
  std::vector<double> values;
  double at(size_t r, size_t c) const { return values[c * rows + r]; }
};

template <typename T>
std::vector<double> ToDoubles(const void* data, size_t count) {
  const T* typed = static_cast<const T*>(data);
  return std::vector<double>(typed, typed + count);
}

class MatFile {
 public:
  explicit MatFile(const std::string& path) : path_(path) {
    if (!std::filesystem::is_regular_file(path)) {
      throw Error("MATLAB file " + path + " does not exist or is not a file");
    }
    internal::CheckMatElementSizes(path, "MATLAB file " + path);
    mat_ = Mat_Open(path.c_str(), MAT_ACC_RDONLY);
    if (mat_ == nullptr) throw Error("MATLAB file " + path + " is not a readable MATLAB .mat file");
  }
  ~MatFile() { Mat_Close(mat_); }
  MatFile(const MatFile&) = delete;
  MatFile& operator=(const MatFile&) = delete;

  bool Has(const char* name) {
    std::unique_ptr<matvar_t, decltype(&Mat_VarFree)> info(Mat_VarReadInfo(mat_, name),
                                                           &Mat_VarFree);
    return info != nullptr;
  }

  Matrix Read(const char* name) {
    const std::string where = "MATLAB file " + path_ + ": variable '" + name + "'";
    std::unique_ptr<matvar_t, decltype(&Mat_VarFree)> var(Mat_VarRead(mat_, name), &Mat_VarFree);
    if (!var) throw Error(where + " is missing (or cannot be read)");
    if (var->rank != 2 || var->isComplex || var->data == nullptr) {
      throw Error(where + " must be a real 2-D numeric array");
    }
    Matrix m;
    m.rows = var->dims[0];
    m.cols = var->dims[1];
    const size_t n = m.rows * m.cols;
    // The dimensions are the file's word; matio's buffer is what it read.
    if ((m.rows != 0 && n / m.rows != m.cols) || var->data_size == 0 ||
        var->nbytes / var->data_size < n) {
      throw Error(where + " holds fewer values than its dimensions " + std::to_string(m.rows) +
                  " x " + std::to_string(m.cols) + " need");
    }
    switch (var->class_type) {
      case MAT_C_DOUBLE:
        m.values = ToDoubles<double>(var->data, n);
        break;
      case MAT_C_SINGLE:
        m.values = ToDoubles<float>(var->data, n);
        break;
      case MAT_C_INT8:
        m.values = ToDoubles<int8_t>(var->data, n);
        break;
      case MAT_C_UINT8:
        m.values = ToDoubles<uint8_t>(var->data, n);
        break;
      case MAT_C_INT16:
        m.values = ToDoubles<int16_t>(var->data, n);
        break;
      case MAT_C_UINT16:
        m.values = ToDoubles<uint16_t>(var->data, n);
        break;
      case MAT_C_INT32:
        m.values = ToDoubles<int32_t>(var->data, n);
        break;
      case MAT_C_UINT32:
        m.values = ToDoubles<uint32_t>(var->data, n);
        break;
      case MAT_C_INT64:
        m.values = ToDoubles<int64_t>(var->data, n);
        break;
      case MAT_C_UINT64:
        m.values = ToDoubles<uint64_t>(var->data, n);
        break;
      default:
        throw Error(where + " must be a dense numeric array (found MATLAB class " +
                    std::to_string(static_cast<int>(var->class_type)) + ")");
    }
    return m;
  }

 private:
  std::string path_;
  mat_t* mat_ = nullptr;
};

std::string MatShape(const Matrix& m) {
  return std::to_string(m.rows) + "x" + std::to_string(m.cols);
}

int64_t WholeNumber(double value, const std::string& where) {
  if (!std::isfinite(value) || value != std::floor(value) || std::fabs(value) > 1e15) {
    throw Error(where + " must hold whole numbers, found " + std::to_string(value));
  }
  return static_cast<int64_t>(value);
}

// A 1 x n or n x 1 array as a list.
std::vector<double> Vector(const Matrix& m, const std::string& where) {
  if (m.rows != 1 && m.cols != 1) throw Error(where + " must be a vector, is " + MatShape(m));
  return m.values;
}

}  // namespace

FeatureMapFilter ImportMatFilter(const std::string& mat_path,
                                 const MatFilterImportOptions& options) {
  if (!(options.vote_threshold >= 0 && options.vote_threshold <= 1)) {
    throw Error(fmt::format(
        "MatFilterImportOptions::vote_threshold must be a fraction of the sets in [0, 1], got {}",
        options.vote_threshold));
  }
  MatFile mat(mat_path);
  const std::string where = "MATLAB file " + mat_path + ": variable ";

  const Matrix total = mat.Read("totalNumCalibImages");
  if (total.values.size() != 1) {
    throw Error(where + "'totalNumCalibImages' must be a scalar, is " + MatShape(total));
  }
  const int64_t num_sets = WholeNumber(total.values[0], where + "'totalNumCalibImages'");
  if (num_sets < 1) throw Error(where + "'totalNumCalibImages' must be positive");

  // finalScores: row 1 = map numbers 1..C (1-based), row 2 = votes.
  const Matrix scores = mat.Read("finalScores");
  if (scores.rows != 2 || scores.cols < 1) {
    throw Error(where + "'finalScores' must be 2 x C (map numbers; votes), is " + MatShape(scores));
  }
  const auto channels = static_cast<int64_t>(scores.cols);
  std::vector<int64_t> votes(scores.cols, -1);
  for (size_t c = 0; c < scores.cols; ++c) {
    const std::string at = where + "'finalScores' column " + std::to_string(c + 1);
    const int64_t map = WholeNumber(scores.at(0, c), at);
    const int64_t vote = WholeNumber(scores.at(1, c), at);
    if (map < 1 || map > channels) {
      throw Error(at + ": map number " + std::to_string(map) + " is outside 1.." +
                  std::to_string(channels));
    }
    if (votes[map - 1] >= 0) throw Error(at + ": map number " + std::to_string(map) + " repeats");
    if (vote < 0 || vote > num_sets) {
      throw Error(at + ": vote " + std::to_string(vote) + " is outside 0..totalNumCalibImages (" +
                  std::to_string(num_sets) + ")");
    }
    votes[map - 1] = vote;
  }

  FeatureMapFilter filter;
  filter.filter_layer = options.filter_layer;
  filter.removed_channels = ChannelsAboveVote(votes, num_sets, options.vote_threshold);
  json& extra = filter.extra;
  extra["extract_layer"] = options.extract_layer;
  extra["channels"] = channels;
  extra["votes"] = votes;
  extra["num_sets"] = num_sets;
  extra["options"] = {{"vote", options.vote_threshold}};
  extra["tool_version"] = ToolkitVersion();

  json source = {{"mat_file", std::filesystem::path(mat_path).filename().string()},
                 {"totalNumCalibImages", num_sets}};
  if (mat.Has("finalMaps")) {
    std::vector<int64_t> maps;
    for (double v : Vector(mat.Read("finalMaps"), where + "'finalMaps'")) {
      const int64_t map = WholeNumber(v, where + "'finalMaps'");
      if (map < 1 || map > channels) {
        throw Error(where + "'finalMaps' holds map number " + std::to_string(map) +
                    ", outside 1.." + std::to_string(channels));
      }
      maps.push_back(map - 1);
    }
    source["finalMaps"] = maps;
  }
  if (mat.Has("mean_map_count")) {
    const std::vector<double> count =
        Vector(mat.Read("mean_map_count"), where + "'mean_map_count'");
    if (count.size() != 1) throw Error(where + "'mean_map_count' must be a scalar");
    // MATLAB stores it as a double; write a whole count as an integer.
    if (count[0] == std::floor(count[0]) && std::fabs(count[0]) < 1e15) {
      source["mean_map_count"] = static_cast<int64_t>(count[0]);
    } else {
      source["mean_map_count"] = count[0];
    }
  }
  extra["source"] = source;

  // Per set only what the file has: J before filtering (diffRef) and the best single-map value
  // of each greedy iteration (maxvalstore; column m holds the value after m maps, zeros unused).
  const bool has_unfiltered = mat.Has("diffRef");
  const bool has_curves = mat.Has("maxvalstore");
  if (has_unfiltered || has_curves) {
    // Both sizes are checked against totalNumCalibImages before the per-set objects are made:
    // the count is the file's word, and only these variables' data can confirm it.
    std::vector<double> unfiltered;
    if (has_unfiltered) {
      unfiltered = Vector(mat.Read("diffRef"), where + "'diffRef'");
      if (static_cast<int64_t>(unfiltered.size()) != num_sets) {
        throw Error(where + "'diffRef' has " + std::to_string(unfiltered.size()) +
                    " values, totalNumCalibImages is " + std::to_string(num_sets));
      }
    }
    Matrix best;
    if (has_curves) {
      best = mat.Read("maxvalstore");
      if (static_cast<int64_t>(best.rows) != num_sets || best.cols > scores.cols) {
        throw Error(where + "'maxvalstore' must be totalNumCalibImages x M with M <= " +
                    std::to_string(channels) + " (" + std::to_string(num_sets) + " x M), is " +
                    MatShape(best));
      }
    }
    json sets = json::array();
    for (int64_t s = 0; s < num_sets; ++s) sets.push_back(json::object());
    if (has_unfiltered) {
      for (int64_t s = 0; s < num_sets; ++s) sets[s]["objective_unfiltered"] = unfiltered[s];
    }
    if (has_curves) {
      for (int64_t s = 0; s < num_sets; ++s) {
        json curve = json::array();
        for (size_t m = 0; m < best.cols; ++m) {
          const double value = best.at(static_cast<size_t>(s), m);
          if (value != 0) curve.push_back({{"num_removed", m + 1}, {"best_single", value}});
        }
        sets[s]["curve"] = curve;
      }
    }
    extra["sets"] = sets;
  }
  return filter;
}

}  // namespace vprfilter
