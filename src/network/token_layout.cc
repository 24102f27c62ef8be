#include "vprfilter/network/token_layout.h"

#include "vprfilter/core/error.h"

namespace vprfilter {

void TokenLayout::Check() const {
  if (prefix_tokens < 0) {
    throw Error("TokenLayout::prefix_tokens must be >= 0, got " + std::to_string(prefix_tokens));
  }
  if (patch_size < 0) {
    throw Error("TokenLayout::patch_size must be >= 0 (0: not a token model), got " +
                std::to_string(patch_size));
  }
  if (patch_size == 0 && prefix_tokens != 0) {
    throw Error("TokenLayout::prefix_tokens is " + std::to_string(prefix_tokens) +
                " but TokenLayout::patch_size is 0 (not a token model)");
  }
}

std::string TokenLayout::Describe() const {
  if (!IsTokenModel()) return "no token_layout";
  return "token_layout {prefix_tokens: " + std::to_string(prefix_tokens) +
         ", patch_size: " + std::to_string(patch_size) + "}";
}

int64_t PrefixTokensOf(const Shape& layer_shape, const Shape& input_shape,
                       const TokenLayout& tokens) {
  if (!tokens.IsTokenModel() || layer_shape.size() != 3 || input_shape.size() != 4) return 0;
  const int64_t patches =
      (input_shape[2] / tokens.patch_size) * (input_shape[3] / tokens.patch_size);
  return layer_shape[1] == tokens.prefix_tokens + patches ? tokens.prefix_tokens : 0;
}

}  // namespace vprfilter
