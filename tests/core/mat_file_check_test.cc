// CheckMatElementSizes: a v5 .mat file whose element tags claim more bytes than their container
// holds is refused before matio allocates what they claim; real files pass.

#include "core/mat_file_check.h"

#include <gtest/gtest.h>
#include <matio.h>
#include <zlib.h>

#include <cstring>
#include <fstream>
#include <iterator>
#include <vector>

#include "test_support.h"
#include "vprfilter/evaluation/ground_truth.h"

namespace vprfilter {
namespace {

// A 4 x 3 double matrix "GPSMatrix" written by matio (v5): the file's bytes.
std::vector<char> ValidMat(const std::string& path,
                           matio_compression compression = MAT_COMPRESSION_NONE) {
  mat_t* mat = Mat_CreateVer(path.c_str(), nullptr, MAT_FT_MAT5);
  EXPECT_NE(mat, nullptr);
  size_t dims[2] = {4, 3};
  std::vector<double> values(12, 1.0);
  matvar_t* var = Mat_VarCreate("GPSMatrix", MAT_C_DOUBLE, MAT_T_DOUBLE, 2, dims, values.data(), 0);
  Mat_VarWrite(mat, var, compression);
  Mat_VarFree(var);
  Mat_Close(mat);
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void Write(const std::string& path, const std::vector<char>& bytes) {
  std::ofstream(path, std::ios::binary)
      .write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

TEST(MatFileCheck, ValidFilesPass) {
  testing::TempDir dir;
  const std::string path = (dir / "ok.mat").string();
  ValidMat(path);
  EXPECT_EQ(testing::ErrorMessageOf([&] { internal::CheckMatElementSizes(path, "gt"); }), "");
  ValidMat(path, MAT_COMPRESSION_ZLIB);
  EXPECT_EQ(testing::ErrorMessageOf([&] { internal::CheckMatElementSizes(path, "gt"); }), "");
  for (const char* shared :
       {"data/reference_files/Nordland_GPSMatrix.mat",
        "data/reference_files/OxfordRobotCar_GPSMatrix_30m.mat",
        "data/reference_files/Nordland_Exp1_finalMaps_filtLayer_7_extractLayer_15.mat"}) {
    const auto file = testing::SharedDirIfPresent() / shared;
    if (!std::filesystem::exists(file)) continue;  // the shared data is optional here
    EXPECT_EQ(testing::ErrorMessageOf([&] { internal::CheckMatElementSizes(file.string(), "gt"); }),
              "")
        << shared;
  }
}

TEST(MatFileCheck, ASizeBeyondItsContainerIsRefused) {
  testing::TempDir dir;
  const std::string path = (dir / "bad.mat").string();
  std::vector<char> bytes = ValidMat(path);
  // The matrix element (tag at byte 128) holds sub-elements: flags at 136, dimensions at 152.
  // Claim 2^31 bytes for the dimensions, then for the matrix itself.
  std::vector<char> sub = bytes;
  sub[152 + 7] = static_cast<char>(0x80);
  Write(path, sub);
  EXPECT_EQ(
      testing::ErrorMessageOf([&] { internal::CheckMatElementSizes(path, "ground truth x"); }),
      "ground truth x: corrupt MATLAB file: the element at byte 152 declares 2147483656 "
      "bytes, its container holds 136");
  std::vector<char> top = bytes;
  top[128 + 7] = static_cast<char>(0x80);
  Write(path, top);
  EXPECT_NE(testing::ErrorMessageOf([&] {
              internal::CheckMatElementSizes(path, "gt");
            }).find("the element at byte 128 declares"),
            std::string::npos);
  // Found by fuzzing: without the header matio's v4 reader allocated what the first bytes said.
  std::vector<char> shifted(4, '\0');
  shifted.insert(shifted.end(), bytes.begin(), bytes.end());
  Write(path, shifted);
  EXPECT_EQ(testing::ErrorMessageOf([&] { internal::CheckMatElementSizes(path, "gt"); }),
            "gt is not a readable MATLAB .mat file (expected the 128-byte header of a v5 or "
            "v7.3 file)");
  // And through the reader the users call.
  Write(path, sub);
  EXPECT_NE(testing::ErrorMessageOf([&] { ReadMatGroundTruth(path); }).find("corrupt MATLAB file"),
            std::string::npos);
}

void Put(std::vector<char>& out, uint32_t word) {
  out.resize(out.size() + 4);
  std::memcpy(out.data() + out.size() - 4, &word, 4);
}

// Found by fuzzing: inside a compressed variable, dimensions of 100000 x 100000 doubles with 8
// bytes of data made matio allocate 80 GB. The header of a matio-written file, then one
// compressed element holding that matrix.
TEST(MatFileCheck, CompressedMatrixWithDimensionsBeyondItsDataIsRefused) {
  testing::TempDir dir;
  const std::string path = (dir / "bomb.mat").string();
  const std::vector<char> valid = ValidMat(path);
  std::vector<char> matrix;                            // miMATRIX: flags, dimensions, name, data
  for (uint32_t w : {6u, 8u, 6u, 0u}) Put(matrix, w);  // miUINT32 flags: mxDOUBLE_CLASS
  for (uint32_t w : {5u, 8u, 100000u, 100000u}) Put(matrix, w);        // miINT32 dimensions
  for (uint32_t w : {(1u << 16) | 1u, uint32_t{'x'}}) Put(matrix, w);  // small miINT8 name "x"
  for (uint32_t w : {9u, 8u, 0u, 0u}) Put(matrix, w);                  // miDOUBLE data: one value
  std::vector<char> element;
  Put(element, 14);
  Put(element, static_cast<uint32_t>(matrix.size()));
  element.insert(element.end(), matrix.begin(), matrix.end());
  uLongf packed_size = compressBound(element.size());
  std::vector<char> packed(packed_size);
  ASSERT_EQ(compress(reinterpret_cast<Bytef*>(packed.data()), &packed_size,
                     reinterpret_cast<const Bytef*>(element.data()), element.size()),
            Z_OK);
  std::vector<char> file(valid.begin(), valid.begin() + 128);
  Put(file, 15);
  Put(file, static_cast<uint32_t>(packed_size));
  file.insert(file.end(), packed.begin(), packed.begin() + packed_size);
  Write(path, file);
  EXPECT_EQ(testing::ErrorMessageOf([&] { internal::CheckMatElementSizes(path, "gt"); }),
            "gt: corrupt MATLAB file: the matrix at byte 24 declares 10000000000 elements, its "
            "element holds 40 bytes");
}

}  // namespace
}  // namespace vprfilter
