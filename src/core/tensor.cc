#include "vprfilter/core/tensor.h"

#include <utility>

#include "vprfilter/core/error.h"

namespace vprfilter {

int64_t NumElements(const Shape& shape) {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  return n;
}

int64_t CheckedNumElements(const Shape& shape, const std::string& what, int64_t limit) {
  for (int64_t d : shape) {
    if (d < 0) throw Error(what + ": shape " + ShapeToString(shape) + " has a negative dimension");
  }
  // The positive dimensions must multiply within int64 whatever the order, even when a 0 makes
  // the count 0: such a shape is malformed, not empty.
  int64_t n = 1;
  bool zero = false;
  for (int64_t d : shape) {
    if (d == 0) {
      zero = true;
    } else if (__builtin_mul_overflow(n, d, &n)) {
      throw Error(what + ": shape " + ShapeToString(shape) +
                  " has more elements than int64 can count");
    }
  }
  if (zero) return 0;
  if (n > limit) {
    throw Error(what + ": shape " + ShapeToString(shape) + " has " + std::to_string(n) +
                " elements, more than the limit of " + std::to_string(limit));
  }
  return n;
}

std::string ShapeToString(const Shape& shape) {
  std::string s;
  for (size_t i = 0; i < shape.size(); ++i) {
    if (i) s += 'x';
    s += std::to_string(shape[i]);
  }
  return s.empty() ? "scalar" : s;
}

Tensor::Tensor(Shape shape, float fill)
    : shape_(std::move(shape)),
      data_(static_cast<size_t>(CheckedNumElements(shape_, "tensor")), fill) {}

Tensor::Tensor(Shape shape, std::vector<float> values)
    : shape_(std::move(shape)), data_(std::move(values)) {
  if (static_cast<int64_t>(data_.size()) != CheckedNumElements(shape_, "tensor")) {
    throw Error("tensor of shape " + ShapeToString(shape_) + " given " +
                std::to_string(data_.size()) + " values");
  }
}

void Tensor::Reshape(Shape shape) {
  if (NumElements(shape) != size()) {
    throw Error("cannot reshape tensor of shape " + ShapeToString(shape_) + " to " +
                ShapeToString(shape));
  }
  shape_ = std::move(shape);
}

}  // namespace vprfilter
