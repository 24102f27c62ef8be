#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace vprfilter {

using Shape = std::vector<int64_t>;

// Number of elements of a shape (1 for a scalar shape {}). Unchecked: for shapes already known
// to be valid (those of existing tensors, or checked by CheckedNumElements).
int64_t NumElements(const Shape& shape);

// The most elements one tensor may have: 2^34 floats (64 GiB). Shapes come from files users
// download (.npy headers, model weights, layer parameters); an absurd one must be a clear Error
// naming the shape, not a std::bad_alloc or an overflowed size.
inline constexpr int64_t kMaxTensorElements = int64_t{1} << 34;

// Number of elements of `shape`, multiplied with overflow checks. Throws Error
// "<what>: shape AxB has a negative dimension", "<what>: shape AxB has more elements than int64
// can count" or "<what>: shape AxB has N elements, more than the limit of M" (M = `limit`).
// `what` names the file, layer or tensor the shape came from.
int64_t CheckedNumElements(const Shape& shape, const std::string& what,
                           int64_t limit = kMaxTensorElements);
// "1x3x227x227".
std::string ShapeToString(const Shape& shape);

// A dense float32 tensor in C order (row-major; NCHW for images). Owns its memory.
class Tensor {
 public:
  Tensor() = default;
  // Error (CheckedNumElements) for a negative dimension or more than kMaxTensorElements.
  explicit Tensor(Shape shape, float fill = 0.0f);
  Tensor(Shape shape, std::vector<float> values);  // values.size() must equal NumElements(shape)

  const Shape& shape() const { return shape_; }
  int rank() const { return static_cast<int>(shape_.size()); }
  int64_t dim(int i) const { return shape_.at(i); }
  int64_t size() const { return static_cast<int64_t>(data_.size()); }
  bool empty() const { return data_.empty(); }

  float* data() { return data_.data(); }
  const float* data() const { return data_.data(); }
  std::vector<float>& values() { return data_; }
  const std::vector<float>& values() const { return data_; }

  // Same data, new shape with the same number of elements.
  void Reshape(Shape shape);

 private:
  Shape shape_;
  std::vector<float> data_;
};

}  // namespace vprfilter
