// Einsum of two operands whose equation is a (batched) matrix product ("bij,bjk->bik",
// "bhid,bhjd->bhij", "...ij,...jk->...ik", "bnd,dk->bnk", transposed operands): converted into
// Transpose, Reshape and MatMul layers. Every other equation (one or three operands, a diagonal,
// a sum over a dim of one operand, a broadcast dim) is refused naming it.

#include <algorithm>
#include <map>
#include <utility>

#include "importers/onnx_internal.h"
#include "vprfilter/core/error.h"

namespace vprfilter::onnx_import {
namespace {

using Node = onnx::NodeProto;
// A dim's label: a letter's code, or 256 + position for the dims an ellipsis stands for (counted
// over the longest ellipsis, right-aligned, as numpy broadcasts them).
using Label = int;
using Labels = std::vector<Label>;
constexpr Label kEllipsisBase = 256;

std::string LabelName(Label l) {
  return l < kEllipsisBase ? std::string(1, static_cast<char>(l))
                           : "...[" + std::to_string(l - kEllipsisBase) + "]";
}

struct Equation {
  std::vector<Labels> inputs;
  Labels output;
};

// Letters of one term, "..." as -1 (at most once).
std::vector<Label> Term(const std::string& term, bool& ok) {
  std::vector<Label> out;
  bool ellipsis = false;
  for (size_t i = 0; i < term.size(); ++i) {
    const char c = term[i];
    if (c == '.') {
      if (ellipsis || term.compare(i, 3, "...") != 0) ok = false;
      ellipsis = true;
      out.push_back(-1);
      i += 2;
    } else if ((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z')) {
      out.push_back(c);
    } else {
      ok = false;
    }
  }
  return out;
}

Equation Parse(ImportContext& ctx, const Node& node, const std::string& text,
               const std::vector<Shape>& shapes) {
  std::string eq;
  for (char c : text) {
    if (c != ' ') eq += c;
  }
  const std::string what = "has equation '" + text + "'";
  const size_t arrow = eq.find("->");
  const std::string lhs = eq.substr(0, arrow);
  std::vector<std::string> terms(1);
  for (char c : lhs) {
    if (c == ',') {
      terms.emplace_back();
    } else {
      terms.back() += c;
    }
  }
  if (terms.size() != shapes.size()) {
    ctx.Fail(node, what + " with " + std::to_string(terms.size()) + " operands for " +
                       std::to_string(shapes.size()) + " inputs");
  }
  bool ok = true;
  std::vector<std::vector<Label>> raw;
  for (const std::string& t : terms) raw.push_back(Term(t, ok));
  std::vector<Label> raw_out;
  if (arrow != std::string::npos) raw_out = Term(eq.substr(arrow + 2), ok);
  if (!ok) ctx.Fail(node, what + ", which is not a valid Einsum equation");
  // The dims each ellipsis stands for.
  std::vector<int64_t> ellipsis(raw.size(), 0);
  int64_t longest = 0;
  for (size_t i = 0; i < raw.size(); ++i) {
    const bool has = std::count(raw[i].begin(), raw[i].end(), -1) > 0;
    const int64_t letters = static_cast<int64_t>(raw[i].size()) - (has ? 1 : 0);
    const int64_t rank = static_cast<int64_t>(shapes[i].size());
    if (has ? letters > rank : letters != rank) {
      ctx.Fail(node, what + ", whose operand " + std::to_string(i) + " names " +
                         std::to_string(letters) + " dims of a rank-" + std::to_string(rank) +
                         " input");
    }
    ellipsis[i] = has ? rank - letters : 0;
    longest = std::max(longest, ellipsis[i]);
  }
  auto expand = [&](const std::vector<Label>& term, int64_t count) {
    Labels labels;
    for (Label l : term) {
      if (l != -1) {
        labels.push_back(l);
        continue;
      }
      for (int64_t k = 0; k < count; ++k) {
        labels.push_back(kEllipsisBase + static_cast<Label>(longest - count + k));
      }
    }
    return labels;
  };
  Equation e;
  for (size_t i = 0; i < raw.size(); ++i) e.inputs.push_back(expand(raw[i], ellipsis[i]));
  if (arrow != std::string::npos) {
    e.output = expand(raw_out, longest);
  } else {  // implicit output: the ellipsis dims, then the letters named once, in order
    for (int64_t k = 0; k < longest; ++k) e.output.push_back(kEllipsisBase + static_cast<Label>(k));
    std::map<Label, int> count;
    for (const Labels& in : e.inputs) {
      for (Label l : in) ++count[l];
    }
    for (const auto& [l, n] : count) {
      if (n == 1 && l < kEllipsisBase) e.output.push_back(l);
    }
  }
  return e;
}

bool Has(const Labels& labels, Label l) {
  return std::find(labels.begin(), labels.end(), l) != labels.end();
}

int64_t Position(const Labels& labels, Label l) {
  return std::find(labels.begin(), labels.end(), l) - labels.begin();
}

// `value` with its dims permuted (output dim d is input dim perm[d]).
ConstValue Permuted(const ConstValue& value, const std::vector<int64_t>& perm) {
  const Shape& in = value.shape;
  Shape out, strides(in.size(), 1);
  for (int64_t d = static_cast<int64_t>(in.size()) - 2; d >= 0; --d) {
    strides[d] = strides[d + 1] * in[d + 1];
  }
  for (int64_t p : perm) out.push_back(in[p]);
  std::vector<float> values(value.floats.size());
  Shape index(out.size(), 0);
  for (size_t i = 0; i < values.size(); ++i) {
    int64_t offset = 0;
    for (size_t d = 0; d < out.size(); ++d) offset += index[d] * strides[perm[d]];
    values[i] = value.floats[offset];
    for (int64_t d = static_cast<int64_t>(out.size()) - 1; d >= 0; --d) {
      if (++index[d] < out[d]) break;
      index[d] = 0;
    }
  }
  return MakeFloats(std::move(out), std::move(values));
}

std::vector<int64_t> PermutationTo(const Labels& from, const Labels& to) {
  std::vector<int64_t> perm;
  for (Label l : to) perm.push_back(Position(from, l));
  return perm;
}

bool IsIdentity(const std::vector<int64_t>& perm) {
  for (size_t d = 0; d < perm.size(); ++d) {
    if (perm[d] != static_cast<int64_t>(d)) return false;
  }
  return true;
}

LayerDef Layer(LayerType type, LayerParams params) {
  LayerDef layer;
  layer.type = type;
  layer.params = std::move(params);
  return layer;
}

// Reshape of a computed tensor: the batch entry 0 copies the batch.
LayerDef ReshapeTo(Shape shape) {
  shape[0] = 0;
  return Layer(LayerType::kReshape, ReshapeParams{std::move(shape)});
}

}  // namespace

void ConvertEinsum(ImportContext& ctx, const Node& node) {
  const std::string text = StringAttribute(ctx, node, "equation", "");
  const std::string what = "has equation '" + text + "'";
  if (node.input_size() != 2) {
    ctx.Fail(node, what + " with " + std::to_string(node.input_size()) +
                       " operands; only matrix products of two operands are supported");
  }
  // A is a computed operand (its dim 0 the batch); B the other one, computed or a constant.
  const int ai = ctx.IsCompute(node.input(0)) ? 0 : 1;
  const ComputeTensor& a = ctx.ComputeInput(node, ai);
  const bool b_computed = ctx.IsCompute(node.input(1 - ai));
  const ComputeTensor* b = b_computed ? &ctx.ComputeInput(node, 1 - ai) : nullptr;
  const ConstValue* b_value = b_computed ? nullptr : &ctx.ConstInput(node, 1 - ai);
  if (b_value != nullptr && b_value->is_int()) ctx.Fail(node, "expects float operands");
  std::vector<Shape> shapes(2);
  shapes[ai] = a.shape;
  shapes[1 - ai] = b_computed ? b->shape : b_value->shape;
  const Equation e = Parse(ctx, node, text, shapes);
  const Labels& la = e.inputs[ai];
  const Labels& lb = e.inputs[1 - ai];
  const std::string not_matmul =
      what + ", which is not a matrix product (only equations whose every label is in both " +
      "operands, or in one operand and the output, each once, are supported): ";
  std::map<Label, int64_t> size;
  for (int i = 0; i < 2; ++i) {
    for (size_t d = 0; d < e.inputs[i].size(); ++d) {
      const Label l = e.inputs[i][d];
      if (std::count(e.inputs[i].begin(), e.inputs[i].end(), l) > 1) {
        ctx.Fail(node, not_matmul + "label " + LabelName(l) + " twice in operand " +
                           std::to_string(i) + " (a diagonal)");
      }
      const auto [it, fresh] = size.emplace(l, shapes[i][d]);
      if (!fresh && it->second != shapes[i][d]) {
        ctx.Fail(node, what + ", whose label " + LabelName(l) + " has size " +
                           std::to_string(it->second) + " and " + std::to_string(shapes[i][d]) +
                           " (broadcasting a dim of size 1 is not supported)");
      }
    }
  }
  for (Label l : e.output) {
    if (std::count(e.output.begin(), e.output.end(), l) > 1 || size.count(l) == 0) {
      ctx.Fail(node, what + ", whose output names label " + LabelName(l) +
                         " twice or without an operand naming it");
    }
  }
  // Batch labels (both operands and the output), rows (A only), columns (B only): in the
  // output's order; contracted labels (both operands, not the output): in A's order.
  Labels batch, rows, cols, contracted;
  for (Label l : e.output) {
    (Has(la, l) && Has(lb, l) ? batch : Has(la, l) ? rows : cols).push_back(l);
  }
  for (Label l : la) {
    if (Has(lb, l) && !Has(e.output, l)) contracted.push_back(l);
  }
  for (const Labels* in : {&la, &lb}) {
    for (Label l : *in) {
      if (!Has(e.output, l) && !(Has(la, l) && Has(lb, l))) {
        ctx.Fail(node, not_matmul + "label " + LabelName(l) + " is summed over in one operand");
      }
    }
  }
  // The engine keeps the batch (dim 0 of every computed tensor) first.
  const Label image = la[0];
  const std::string batch_moves =
      what + ", which moves or contracts the batch dimension (label " + LabelName(image) +
      "; it must be the first dim of the output and of every computed operand)";
  if (e.output.empty() || e.output[0] != image || (b_computed && lb[0] != image) ||
      (!batch.empty() && batch[0] != image)) {
    ctx.Fail(node, batch_moves);
  }
  auto product = [&](const Labels& labels) {
    int64_t n = 1;
    for (Label l : labels) n *= size.at(l);
    return n;
  };
  auto sizes = [&](const Labels& labels) {
    Shape s;
    for (Label l : labels) s.push_back(size.at(l));
    return s;
  };
  auto concat = [](Labels x, const Labels& y) {
    x.insert(x.end(), y.begin(), y.end());
    return x;
  };
  const std::string base = node.output(0) + "/einsum_";
  // Rows stay separate dims without batch labels: the first of them is the batch.
  Shape a_shape = batch.empty() ? sizes(rows) : sizes(batch);
  if (!batch.empty()) a_shape.push_back(product(rows));
  a_shape.push_back(product(contracted));
  Shape b_shape = sizes(batch);
  b_shape.push_back(product(contracted));
  b_shape.push_back(product(cols));
  Shape c_shape = a_shape;
  c_shape.back() = product(cols);
  const Labels c_labels = concat(concat(batch, rows), cols);
  const std::vector<int64_t> out_perm = PermutationTo(c_labels, e.output);
  const Shape c_split = sizes(c_labels);
  // The steps after the product, so that the last one is named after the node's output.
  const bool split_c = c_split != c_shape;
  const bool permute_c = !IsIdentity(out_perm);

  auto prepare = [&](const ComputeTensor& x, const Labels& labels, const Labels& layout,
                     const Shape& shape, const std::string& name) {
    const ComputeTensor* t = &x;
    const std::vector<int64_t> perm = PermutationTo(labels, layout);
    if (!IsIdentity(perm)) {
      t = &EmitNamedLayer(ctx, node, name + "_t",
                          Layer(LayerType::kTranspose, TransposeParams{perm}), {t});
    }
    if (t->shape != shape) t = &EmitNamedLayer(ctx, node, name, ReshapeTo(shape), {t});
    return t;
  };
  const Labels a_layout = concat(concat(batch, rows), contracted);
  const Labels b_layout = concat(concat(batch, contracted), cols);
  const ComputeTensor* a_ready = prepare(a, la, a_layout, a_shape, base + "a");
  LayerDef matmul = Layer(LayerType::kMatMul, MatMulParams{});
  std::vector<const ComputeTensor*> inputs = {a_ready};
  if (b_computed) {
    inputs.push_back(prepare(*b, lb, b_layout, b_shape, base + "b"));
  } else {
    ConstValue w = Permuted(*b_value, PermutationTo(lb, b_layout));
    matmul.blobs.emplace_back(b_shape, std::move(w.floats));
  }
  if (!split_c && !permute_c) {
    EmitLayer(ctx, node, std::move(matmul), inputs);
    return;
  }
  const ComputeTensor* c = &EmitNamedLayer(ctx, node, base + "matmul", std::move(matmul), inputs);
  if (split_c && permute_c) c = &EmitNamedLayer(ctx, node, base + "split", ReshapeTo(c_split), {c});
  if (permute_c) {
    EmitLayer(ctx, node, Layer(LayerType::kTranspose, TransposeParams{out_perm}), {c});
  } else {
    EmitLayer(ctx, node, ReshapeTo(c_split), {c});
  }
}

}  // namespace vprfilter::onnx_import
