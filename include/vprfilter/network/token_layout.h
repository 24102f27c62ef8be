#pragma once

#include <cstdint>
#include <string>

#include "vprfilter/core/tensor.h"

namespace vprfilter {

// How a vision transformer lays out its tokens: a block's output is N x T x C, T = prefix_tokens
// (the class token and any register tokens, first) + the patch tokens, one per patch of
// patch_size x patch_size pixels in row-major order. A model card's optional "token_layout"
// (docs/model_card.md); the default (patch_size 0) means the model has no token layers.
struct TokenLayout {
  int64_t prefix_tokens = 0;  // tokens before the patch tokens (>= 0)
  int64_t patch_size = 0;     // pixels per patch side; 0 = not a token model

  bool IsTokenModel() const { return patch_size > 0; }
  // Error naming the field: prefix_tokens < 0, patch_size < 0, or prefix tokens without a patch
  // size.
  void Check() const;
  // "token_layout {prefix_tokens: 1, patch_size: 16}", or "no token_layout", for messages.
  std::string Describe() const;
  bool operator==(const TokenLayout&) const = default;
};

// The prefix tokens of a layer output of `layer_shape` (batch included) in a network whose input
// is `input_shape` (N x C x H x W): tokens.prefix_tokens for a token tensor N x T x C with T =
// prefix_tokens + (H / patch_size) x (W / patch_size), else 0 (not a token tensor, or one before
// the class token is prepended).
int64_t PrefixTokensOf(const Shape& layer_shape, const Shape& input_shape,
                       const TokenLayout& tokens);

}  // namespace vprfilter
