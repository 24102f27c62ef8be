// Readers of explicit ground-truth matrices and lists: .mat, .npy and CSV (method.md section 8).
#include <matio.h>

#include <cmath>
#include <filesystem>
#include <memory>

#include "core/mat_file_check.h"
#include "evaluation/csv_table.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/evaluation/ground_truth.h"

namespace vprfilter {
namespace {

using MatVar = std::unique_ptr<matvar_t, decltype(&Mat_VarFree)>;

// Whether element i of a typed matio buffer is nonzero.
bool NonZero(const void* data, enum matio_types type, size_t i, const std::string& where) {
  switch (type) {
    case MAT_T_DOUBLE:
      return static_cast<const double*>(data)[i] != 0;
    case MAT_T_SINGLE:
      return static_cast<const float*>(data)[i] != 0;
    case MAT_T_INT8:
      return static_cast<const int8_t*>(data)[i] != 0;
    case MAT_T_UINT8:
      return static_cast<const uint8_t*>(data)[i] != 0;
    case MAT_T_INT16:
      return static_cast<const int16_t*>(data)[i] != 0;
    case MAT_T_UINT16:
      return static_cast<const uint16_t*>(data)[i] != 0;
    case MAT_T_INT32:
      return static_cast<const int32_t*>(data)[i] != 0;
    case MAT_T_UINT32:
      return static_cast<const uint32_t*>(data)[i] != 0;
    case MAT_T_INT64:
      return static_cast<const int64_t*>(data)[i] != 0;
    case MAT_T_UINT64:
      return static_cast<const uint64_t*>(data)[i] != 0;
    default:
      throw Error(where + " has an unsupported element type " +
                  std::to_string(static_cast<int>(type)) + ", expected a numeric or logical array");
  }
}

// MATLAB stores sparse matrices by column, and the columns are queries: each column's row list is
// exactly the query's reference list.
std::vector<std::vector<int64_t>> SparseColumns(const matvar_t& var, const std::string& where) {
  const auto* sparse = static_cast<const mat_sparse_t*>(var.data);
  const size_t rows = var.dims[0], cols = var.dims[1];
  if (sparse == nullptr || sparse->njc < cols + 1) throw Error(where + ": malformed sparse matrix");
  std::vector<std::vector<int64_t>> columns(cols);
  for (size_t q = 0; q < cols; ++q) {
    for (size_t i = sparse->jc[q]; i < sparse->jc[q + 1]; ++i) {
      if (i >= sparse->nir || sparse->ir[i] >= rows) {
        throw Error(where + ": malformed sparse matrix");
      }
      // A stored zero (possible in MATLAB files) is not a match.
      const bool value = sparse->data == nullptr || i >= sparse->ndata ||
                         NonZero(sparse->data, var.data_type, i, where);
      if (value) columns[q].push_back(sparse->ir[i]);
    }
  }
  return columns;
}

std::vector<std::vector<int64_t>> DenseColumns(const matvar_t& var, const std::string& where) {
  const size_t rows = var.dims[0], cols = var.dims[1];
  if (var.data == nullptr && rows * cols > 0) throw Error(where + " has no data");
  // The dimensions are the file's word; matio's buffer is what it read.
  const size_t n = rows * cols;
  if ((rows != 0 && n / rows != cols) ||
      (n > 0 && (var.data_size == 0 || var.nbytes / var.data_size < n))) {
    throw Error(where + " holds fewer values than its dimensions " + std::to_string(rows) + " x " +
                std::to_string(cols) + " need");
  }
  std::vector<std::vector<int64_t>> columns(cols);
  for (size_t q = 0; q < cols; ++q) {
    for (size_t r = 0; r < rows; ++r) {
      if (NonZero(var.data, var.data_type, q * rows + r, where)) columns[q].push_back(r);
    }
  }
  return columns;
}

// What a CSV may claim, since its indices alone size the ground truth when the shape is
// inferred (found by fuzzing: one line naming query 10^12 asked for 38 GB): 10 million frames a
// traverse (11 days at 10 Hz) and 2^26 true pairs (a +-10 frame tolerance over 3 million queries).
constexpr int64_t kMaxCsvFrames = 10'000'000;
constexpr int64_t kMaxCsvPairs = int64_t{1} << 26;

}  // namespace

GroundTruth ReadMatGroundTruth(const std::string& path, const std::string& variable) {
  if (!std::filesystem::is_regular_file(path)) {
    throw Error("ground truth " + path + " does not exist or is not a file");
  }
  internal::CheckMatElementSizes(path, "ground truth " + path);
  std::unique_ptr<mat_t, decltype(&Mat_Close)> mat(Mat_Open(path.c_str(), MAT_ACC_RDONLY),
                                                   &Mat_Close);
  if (!mat) throw Error("ground truth " + path + " is not a readable MATLAB .mat file");
  const std::string where = "ground truth " + path + ": variable '" + variable + "'";
  MatVar var(Mat_VarRead(mat.get(), variable.c_str()), &Mat_VarFree);
  if (!var) throw Error(where + " is missing (or cannot be read)");
  if (var->rank != 2 || var->isComplex) {
    throw Error(where + " must be a real 2-D references x queries matrix");
  }
  const auto num_references = static_cast<int64_t>(var->dims[0]);
  if (var->class_type == MAT_C_SPARSE) {
    return GroundTruth(num_references, SparseColumns(*var, where));
  }
  switch (var->class_type) {
    case MAT_C_DOUBLE:
    case MAT_C_SINGLE:
    case MAT_C_INT8:
    case MAT_C_UINT8:
    case MAT_C_INT16:
    case MAT_C_UINT16:
    case MAT_C_INT32:
    case MAT_C_UINT32:
    case MAT_C_INT64:
    case MAT_C_UINT64:
      return GroundTruth(num_references, DenseColumns(*var, where));
    default:
      throw Error(where + " must be a sparse or dense numeric/logical matrix (found MATLAB class " +
                  std::to_string(static_cast<int>(var->class_type)) + ")");
  }
}

GroundTruth ReadNpyGroundTruth(const std::string& path) {
  const Tensor matrix = ReadNpy(path);
  if (matrix.rank() != 2) {
    throw Error("ground truth " + path + " must be a 2-D references x queries array, has shape " +
                ShapeToString(matrix.shape()));
  }
  const int64_t refs = matrix.dim(0), queries = matrix.dim(1);
  std::vector<std::vector<int64_t>> columns(queries);
  // Row-major: walking references in the outer loop keeps every column list sorted.
  for (int64_t r = 0; r < refs; ++r) {
    const float* row = matrix.data() + r * queries;
    for (int64_t q = 0; q < queries; ++q) {
      if (row[q] != 0) columns[q].push_back(r);
    }
  }
  return GroundTruth(refs, columns);
}

GroundTruth ReadCsvGroundTruth(const std::string& path, int64_t num_references,
                               int64_t num_queries) {
  const internal::CsvTable table = internal::ReadCsvTable(path);
  const int query_col = table.Column("query");
  const int ref_col = table.Column("reference");
  const int first_col = table.Column("first"), last_col = table.Column("last");
  const bool pairs = query_col >= 0 && ref_col >= 0 && table.header.size() == 2;
  const bool ranges = query_col >= 0 && first_col >= 0 && last_col >= 0 && table.header.size() == 3;
  if (!pairs && !ranges) {
    throw Error("ground truth " + path +
                ": expected a header 'query,reference' (pairs) or 'query,first,last' (inclusive "
                "ranges)");
  }
  auto index = [&](size_t row, int col) {
    const double value = internal::CsvNumber(table, path, row, col);
    if (value < 0 || value != std::floor(value) || value >= static_cast<double>(kMaxCsvFrames)) {
      throw Error("ground truth " + path + " line " + std::to_string(table.row_lines[row]) +
                  ": column '" + table.header[col] + "' must be a 0-based index below " +
                  std::to_string(kMaxCsvFrames) + ", found " + table.rows[row][col]);
    }
    return static_cast<int64_t>(value);
  };
  struct Range {
    int64_t query, first, last;
  };
  std::vector<Range> entries;
  int64_t max_query = -1, max_ref = -1, pairs_total = 0;
  for (size_t row = 0; row < table.rows.size(); ++row) {
    Range e{index(row, query_col), 0, 0};
    e.first = index(row, pairs ? ref_col : first_col);
    e.last = pairs ? e.first : index(row, last_col);
    if (e.last < e.first) {
      throw Error("ground truth " + path + " line " + std::to_string(table.row_lines[row]) +
                  ": 'last' (" + std::to_string(e.last) + ") is before 'first' (" +
                  std::to_string(e.first) + ")");
    }
    max_query = std::max(max_query, e.query);
    max_ref = std::max(max_ref, e.last);
    pairs_total += e.last - e.first + 1;
    if (pairs_total > kMaxCsvPairs) {
      throw Error("ground truth " + path + " line " + std::to_string(table.row_lines[row]) +
                  ": the ranges so far hold more than " + std::to_string(kMaxCsvPairs) +
                  " true pairs, the limit");
    }
    entries.push_back(e);
  }
  if (num_references < 0) num_references = max_ref + 1;
  if (num_queries < 0) num_queries = max_query + 1;
  if (max_query >= num_queries || max_ref >= num_references) {
    throw Error("ground truth " + path + " names query " + std::to_string(max_query) +
                " / reference " + std::to_string(max_ref) + ", but the descriptors are " +
                std::to_string(num_references) + " references x " + std::to_string(num_queries) +
                " queries");
  }
  std::vector<std::vector<int64_t>> columns(num_queries);
  for (const Range& e : entries) {
    for (int64_t r = e.first; r <= e.last; ++r) columns[e.query].push_back(r);
  }
  return GroundTruth(num_references, columns);
}

}  // namespace vprfilter
