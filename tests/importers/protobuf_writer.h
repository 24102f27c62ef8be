#pragma once

// Test helper shared by the Caffe importer tests: a minimal protobuf wire-format encoder,
// independent of our caffe.proto, so that the tests check the field numbers against Caffe's
// rather than against themselves, and can write blobs whose declared shape their data lacks.

#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

namespace vprfilter::testing {

class Pb {
 public:
  Pb& Varint(int field, uint64_t v) {
    Key(field, 0);
    Put(v);
    return *this;
  }
  Pb& Bytes(int field, const std::string& bytes) {
    Key(field, 2);
    Put(bytes.size());
    out_ += bytes;
    return *this;
  }
  Pb& Message(int field, const Pb& message) { return Bytes(field, message.out_); }
  Pb& PackedFloats(int field, const std::vector<float>& values) {
    std::string bytes;
    for (float f : values) {
      uint32_t u;
      std::memcpy(&u, &f, 4);
      for (int i = 0; i < 4; ++i) bytes += static_cast<char>((u >> (8 * i)) & 0xff);
    }
    return Bytes(field, bytes);
  }
  Pb& PackedVarints(int field, const std::vector<int64_t>& values) {
    Pb packed;
    for (int64_t v : values) packed.Put(static_cast<uint64_t>(v));
    return Bytes(field, packed.out_);
  }
  const std::string& str() const { return out_; }

 private:
  void Key(int field, int wire_type) { Put((static_cast<uint64_t>(field) << 3) | wire_type); }
  void Put(uint64_t v) {
    for (; v >= 0x80; v >>= 7) out_ += static_cast<char>((v & 0x7f) | 0x80);
    out_ += static_cast<char>(v);
  }
  std::string out_;
};

}  // namespace vprfilter::testing
