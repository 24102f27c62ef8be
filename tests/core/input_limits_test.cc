// Limits before allocation (core): checked shape products, the tensor element limit, and .npy
// headers that claim more than the file holds. Every hostile case would allocate terabytes (or
// wrap around) without its check, so a missing check crashes the test rather than passing it.

#include <sys/resource.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>

#include "test_support.h"
#include "vprfilter/core/error.h"
#include "vprfilter/core/npy.h"
#include "vprfilter/core/tensor.h"

namespace vprfilter {
namespace {

using testing::ErrorMessageOf;
using ::testing::HasSubstr;

TEST(CheckedNumElements, CountsAndRefusesNegativeOverflowingAndHugeShapes) {
  EXPECT_EQ(CheckedNumElements({2, 3, 4}, "t"), 24);
  EXPECT_EQ(CheckedNumElements({}, "t"), 1);
  EXPECT_EQ(CheckedNumElements({5, 0, 7}, "t"), 0);
  EXPECT_EQ(CheckedNumElements({int64_t{1} << 34}, "t"), int64_t{1} << 34);
  EXPECT_EQ(ErrorMessageOf([] {
              CheckedNumElements({3, -1}, "w");
            }),
            "w: shape 3x-1 has a negative dimension");
  EXPECT_EQ(ErrorMessageOf([] {
              CheckedNumElements({int64_t{1} << 32, int64_t{1} << 32}, "w");
            }),
            "w: shape 4294967296x4294967296 has more elements than int64 can count");
  // A zero does not hide the overflow of the others, in whichever order.
  EXPECT_EQ(ErrorMessageOf([] {
              CheckedNumElements({0, int64_t{1} << 32, int64_t{1} << 32}, "w");
            }),
            "w: shape 0x4294967296x4294967296 has more elements than int64 can count");
  EXPECT_EQ(ErrorMessageOf([] { CheckedNumElements({(int64_t{1} << 34) + 1}, "w"); }),
            "w: shape 17179869185 has 17179869185 elements, more than the limit of 17179869184");
  EXPECT_EQ(ErrorMessageOf([] {
              CheckedNumElements({10, 10}, "w", 99);
            }),
            "w: shape 10x10 has 100 elements, more than the limit of 99");
}

TEST(TensorLimits, AnAbsurdShapeIsAnErrorGivingTheShapeNotBadAlloc) {
  EXPECT_EQ(ErrorMessageOf([] {
              Tensor t({1 << 20, 1 << 20});
            }),
            "tensor: shape 1048576x1048576 has 1099511627776 elements, more than the limit of "
            "17179869184");
  EXPECT_EQ(ErrorMessageOf([] {
              Tensor t({2, -3});
            }),
            "tensor: shape 2x-3 has a negative dimension");
  EXPECT_EQ(ErrorMessageOf([] {
              Tensor t({-1, -1}, std::vector<float>(1));
            }),
            "tensor: shape -1x-1 has a negative dimension");
}

// A .npy file with `dict` as its header (padded like numpy) followed by `data`.
std::string Npy(const std::string& dict, const std::string& data, int major = 1) {
  std::string header = dict;
  const size_t prefix = major == 1 ? 10 : 12;
  while ((prefix + header.size() + 1) % 64 != 0) header += ' ';
  header += '\n';
  std::string out = "\x93NUMPY";
  out += static_cast<char>(major);
  out += '\0';
  const size_t n = header.size();
  out += static_cast<char>(n & 0xff);
  out += static_cast<char>((n >> 8) & 0xff);
  if (major != 1) out += std::string(2, '\0');
  return out + header + data;
}

std::string F4Dict(const std::string& shape) {
  return "{'descr': '<f4', 'fortran_order': False, 'shape': " + shape + ", }";
}

// Limits this process's address space to what it uses now plus `bytes` (RLIMIT_AS), for a child
// process: allocations beyond that fail with std::bad_alloc.
void LimitAddressSpaceGrowth(uint64_t bytes) {
  std::ifstream status("/proc/self/status");
  uint64_t used_kb = 0;
  for (std::string line; std::getline(status, line);) {
    if (line.rfind("VmSize:", 0) == 0) used_kb = std::stoull(line.substr(7));
  }
  const rlimit limit{used_kb * 1024 + bytes, used_kb * 1024 + bytes};
  if (used_kb == 0 || ::setrlimit(RLIMIT_AS, &limit) != 0) {
    std::fprintf(stderr, "cannot limit the address space\n");
    std::fflush(stderr);
    std::_Exit(2);
  }
}

class NpyLimits : public ::testing::Test {
 protected:
  std::string Write(const std::string& bytes) {
    const std::string path = (dir_ / "hostile.npy").string();
    std::ofstream(path, std::ios::binary) << bytes;
    return path;
  }
  std::string ReadError(const std::string& bytes) {
    const std::string path = Write(bytes);
    return ErrorMessageOf([&] { ReadNpy(path); });
  }
  testing::TempDir dir_;
};

TEST_F(NpyLimits, TerabyteShapeIsRefusedBeforeAllocating) {
  const std::string path = (dir_ / "hostile.npy").string();
  // 10^12 floats = 4 TB, with 8 bytes of data.
  EXPECT_EQ(ReadError(Npy(F4Dict("(1000000, 1000000)"), std::string(8, '\0'))),
            path +
                ": .npy header: shape 1000000x1000000 has 1000000000000 elements, more than "
                "the limit of 17179869184");
  // The header alone (what memory-mapping a descriptor shard reads) is refused the same way.
  EXPECT_EQ(ErrorMessageOf([&] { ReadNpyHeader(path); }),
            path +
                ": .npy header: shape 1000000x1000000 has 1000000000000 elements, more than "
                "the limit of 17179869184");
}

TEST_F(NpyLimits, ShapeWhoseProductOverflowsIsRefused) {
  const std::string path = (dir_ / "hostile.npy").string();
  EXPECT_EQ(ReadError(Npy(F4Dict("(4294967296, 4294967296, 16)"), "")),
            path +
                ": .npy header: shape 4294967296x4294967296x16 has more elements than int64 "
                "can count");
  // A dimension that does not even fit in int64.
  EXPECT_THAT(ReadError(Npy(F4Dict("(99999999999999999999,)"), "")),
              HasSubstr(path + ": malformed .npy header (dimension does not fit in int64"));
}

TEST_F(NpyLimits, DataSizeMustMatchTheFileSize) {
  const std::string path = (dir_ / "hostile.npy").string();
  // Within the limit, but 4 MB claimed and 8 bytes present.
  EXPECT_EQ(ReadError(Npy(F4Dict("(1000, 1000)"), std::string(8, '\0'))),
            path +
                " is truncated: shape (1000, 1000) of '<f4' needs 4000000 data bytes, the file "
                "has 8");
  EXPECT_EQ(ReadError(Npy(F4Dict("(2,)"), std::string(12, '\0'))),
            path +
                ": shape (2,) of '<f4' needs 8 data bytes, the file has 12 (the header "
                "disagrees with the file size)");
  EXPECT_EQ(ReadNpy(Write(Npy(F4Dict("(2,)"), std::string(8, '\0')))).size(), 2);
}

TEST_F(NpyLimits, HeaderLengthBeyondTheFileIsATruncatedHeader) {
  // Version 2.0 has a 4-byte header length: 0xffffffff announced, a few bytes present.
  std::string bytes = "\x93NUMPY\x02";
  bytes += '\0';
  bytes += std::string(4, '\xff');
  bytes += "{'descr': '<f4'";
  const std::string path = Write(bytes);
  EXPECT_EQ(ErrorMessageOf([&] { ReadNpyHeader(path); }), path + ": truncated .npy header");
  EXPECT_EQ(ErrorMessageOf([&] { ReadNpy(path); }), path + ": truncated .npy header");
}

// 0xF0000000 header bytes announced in a 27-byte file: 8 + 4 + 0xF0000000 does not wrap in 32 bits
// (0xffffffff above does), so only the clamp of the announced size to the file's keeps the reader
// from allocating 4 GB. Read in a child process (a death test: forked, so the limit stays there)
// whose address space may grow by 1 GiB only, the allocation would fail with std::bad_alloc
// instead of giving the message.
TEST_F(NpyLimits, AnnouncedHeaderLengthIsClampedToTheFileSize) {
  std::string bytes = "\x93NUMPY\x02";
  bytes += '\0';
  bytes += std::string("\x00\x00\x00\xf0", 4);
  bytes += "{'descr': '<f4'";
  ASSERT_EQ(bytes.size(), 27u);
  const std::string path = Write(bytes);
  for (const bool header_only : {true, false}) {
    EXPECT_EXIT(
        {
          LimitAddressSpaceGrowth(uint64_t{1} << 30);
          const std::string message = ErrorMessageOf([&] {
            if (header_only) {
              ReadNpyHeader(path);
            } else {
              ReadNpy(path);
            }
          });
          std::fprintf(stderr, "message: %s\n", message.c_str());
          std::fflush(stderr);
          std::_Exit(message == path + ": truncated .npy header" ? 0 : 1);
        },
        ::testing::ExitedWithCode(0), "truncated \\.npy header")
        << (header_only ? "ReadNpyHeader" : "ReadNpy");
  }
}

}  // namespace
}  // namespace vprfilter
