#include "vprfilter/core/npy.h"

#include <algorithm>
#include <bit>
#include <cctype>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <optional>
#include <string_view>
#include <utility>
#include <vector>

#include "vprfilter/core/atomic_file.h"
#include "vprfilter/core/error.h"

// The .npy format (numpy/lib/format.py): magic "\x93NUMPY", major and minor version bytes, header
// length (uint16 LE for 1.0, uint32 LE for 2.0/3.0), then a Python dict literal
// {'descr': ..., 'fortran_order': ..., 'shape': (...), } padded with spaces and ended by '\n',
// then the raw array data.

namespace vprfilter {
namespace {

static_assert(std::endian::native == std::endian::little,
              "npy reading/writing assumes a little-endian host");

constexpr char kMagic[] = "\x93NUMPY";
constexpr size_t kMagicSize = 6;

// ---- header parsing: just enough of Python literal syntax for what numpy writes ----

struct HeaderValue {
  enum class Kind { kString, kBool, kTuple, kOther } kind = Kind::kOther;
  std::string text;
  bool flag = false;
  std::vector<int64_t> ints;
};

class HeaderParser {
 public:
  HeaderParser(std::string_view text, const std::string& path) : text_(text), path_(path) {}

  std::vector<std::pair<std::string, HeaderValue>> ParseDict() {
    std::vector<std::pair<std::string, HeaderValue>> entries;
    Expect('{');
    for (;;) {
      SkipSpace();
      if (Peek() == '}') break;
      std::string key = ParseString();
      SkipSpace();
      Expect(':');
      SkipSpace();
      entries.emplace_back(std::move(key), ParseValue());
      SkipSpace();
      if (Peek() == ',') {
        ++pos_;
        continue;
      }
      if (Peek() != '}') Fail("expected ',' or '}'");
    }
    return entries;
  }

 private:
  [[noreturn]] void Fail(const std::string& what) const {
    throw Error(path_ + ": malformed .npy header (" + what + " at offset " + std::to_string(pos_) +
                " of \"" + std::string(text_) + "\")");
  }
  char Peek() const { return pos_ < text_.size() ? text_[pos_] : '\0'; }
  void SkipSpace() {
    while (pos_ < text_.size() && std::isspace(static_cast<unsigned char>(text_[pos_]))) ++pos_;
  }
  void Expect(char c) {
    SkipSpace();
    if (Peek() != c) Fail(std::string("expected '") + c + "'");
    ++pos_;
  }
  std::string ParseString() {
    const char quote = Peek();
    if (quote != '\'' && quote != '"') Fail("expected a quoted string");
    const size_t end = text_.find(quote, pos_ + 1);
    if (end == std::string_view::npos) Fail("unterminated string");
    std::string s(text_.substr(pos_ + 1, end - pos_ - 1));
    pos_ = end + 1;
    return s;
  }
  int64_t ParseInt() {
    SkipSpace();
    const size_t start = pos_;
    while (std::isdigit(static_cast<unsigned char>(Peek()))) ++pos_;
    if (pos_ == start) Fail("expected a non-negative integer");
    // By hand rather than std::stoll, whose out_of_range would escape as a non-Error.
    int64_t v = 0;
    for (size_t i = start; i < pos_; ++i) {
      if (__builtin_mul_overflow(v, int64_t{10}, &v) ||
          __builtin_add_overflow(v, int64_t{text_[i] - '0'}, &v)) {
        pos_ = start;
        Fail("dimension does not fit in int64");
      }
    }
    if (Peek() == 'L') ++pos_;  // Python 2 long literal, e.g. (3L, 256L)
    return v;
  }
  // Skips a nested list/tuple/dict value we do not interpret (e.g. a structured dtype).
  void SkipNested() {
    int depth = 0;
    do {
      const char c = Peek();
      if (c == '\0') Fail("unterminated bracket");
      if (c == '\'' || c == '"') {
        ParseString();
        continue;
      }
      if (c == '[' || c == '(' || c == '{') ++depth;
      if (c == ']' || c == ')' || c == '}') --depth;
      ++pos_;
    } while (depth > 0);
  }
  HeaderValue ParseValue() {
    HeaderValue v;
    const char c = Peek();
    if (c == '\'' || c == '"') {
      v.kind = HeaderValue::Kind::kString;
      v.text = ParseString();
    } else if (text_.substr(pos_, 4) == "True") {
      v.kind = HeaderValue::Kind::kBool;
      v.flag = true;
      pos_ += 4;
    } else if (text_.substr(pos_, 5) == "False") {
      v.kind = HeaderValue::Kind::kBool;
      pos_ += 5;
    } else if (c == '(') {
      v.kind = HeaderValue::Kind::kTuple;
      ++pos_;
      for (;;) {
        SkipSpace();
        if (Peek() == ')') break;
        v.ints.push_back(ParseInt());
        SkipSpace();
        if (Peek() == ',')
          ++pos_;
        else if (Peek() != ')')
          Fail("expected ',' or ')' in shape");
      }
      ++pos_;
    } else if (c == '[' || c == '{') {
      SkipNested();
    } else {
      Fail("unexpected value");
    }
    return v;
  }

  std::string_view text_;
  const std::string& path_;
  size_t pos_ = 0;
};

// ---- element conversion ----

struct DType {
  char kind = 0;      // 'f' float, 'i' signed, 'u' unsigned, 'b' bool
  int size = 0;       // bytes per element
  bool swap = false;  // big-endian data on this little-endian host
};

std::optional<DType> ParseDType(const std::string& descr) {
  if (descr.size() < 3) return std::nullopt;
  const char order = descr[0];
  if (order != '<' && order != '>' && order != '|' && order != '=') return std::nullopt;
  DType t;
  t.kind = descr[1];
  try {
    size_t used = 0;
    t.size = std::stoi(descr.substr(2), &used);
    if (used != descr.size() - 2) return std::nullopt;
  } catch (const std::exception&) {
    return std::nullopt;
  }
  t.swap = order == '>' && t.size > 1;
  const bool ok = (t.kind == 'f' && (t.size == 4 || t.size == 8)) ||
                  (t.kind == 'b' && t.size == 1) ||
                  ((t.kind == 'i' || t.kind == 'u') &&
                   (t.size == 1 || t.size == 2 || t.size == 4 || t.size == 8));
  if (!ok) return std::nullopt;
  return t;
}

template <typename T>
T Load(const unsigned char* p, bool swap) {
  unsigned char bytes[sizeof(T)];
  std::memcpy(bytes, p, sizeof(T));
  if (swap) std::reverse(bytes, bytes + sizeof(T));
  T v;
  std::memcpy(&v, bytes, sizeof(T));
  return v;
}

float ElementAt(const unsigned char* p, const DType& t) {
  switch (t.kind) {
    case 'f':
      return t.size == 4 ? Load<float>(p, t.swap) : static_cast<float>(Load<double>(p, t.swap));
    case 'b':
      return *p != 0 ? 1.0f : 0.0f;
    case 'i':
      switch (t.size) {
        case 1:
          return static_cast<float>(Load<int8_t>(p, false));
        case 2:
          return static_cast<float>(Load<int16_t>(p, t.swap));
        case 4:
          return static_cast<float>(Load<int32_t>(p, t.swap));
        default:
          return static_cast<float>(Load<int64_t>(p, t.swap));
      }
    default:  // 'u'
      switch (t.size) {
        case 1:
          return static_cast<float>(Load<uint8_t>(p, false));
        case 2:
          return static_cast<float>(Load<uint16_t>(p, t.swap));
        case 4:
          return static_cast<float>(Load<uint32_t>(p, t.swap));
        default:
          return static_cast<float>(Load<uint64_t>(p, t.swap));
      }
  }
}

std::string FormatShape(const Shape& shape) {
  std::string s = "(";
  for (size_t i = 0; i < shape.size(); ++i) {
    if (i) s += ", ";
    s += std::to_string(shape[i]);
  }
  if (shape.size() == 1) s += ',';
  return s + ")";
}

uint32_t ReadLittleEndian(const unsigned char* p, int bytes) {
  uint32_t v = 0;
  for (int i = bytes - 1; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}

}  // namespace

void WriteNpy(const std::string& path, const Tensor& tensor) {
  std::string header =
      "{'descr': '<f4', 'fortran_order': False, 'shape': " + FormatShape(tensor.shape()) + ", }";
  // numpy pads so that the data starts at a multiple of 64 bytes (aligned memory mapping).
  const size_t prefix = kMagicSize + 2 + 2;
  while ((prefix + header.size() + 1) % 64 != 0) header += ' ';
  header += '\n';
  if (header.size() > 65535) throw Error(path + ": tensor rank too large for a .npy 1.0 header");

  AtomicFileWriter writer(path);
  auto& out = writer.stream();
  out.write(kMagic, kMagicSize);
  const unsigned char version_and_length[4] = {1, 0, static_cast<unsigned char>(header.size()),
                                               static_cast<unsigned char>(header.size() >> 8)};
  out.write(reinterpret_cast<const char*>(version_and_length), 4);
  out.write(header.data(), static_cast<std::streamsize>(header.size()));
  out.write(reinterpret_cast<const char*>(tensor.data()),
            static_cast<std::streamsize>(tensor.size() * sizeof(float)));
  writer.Commit();
}

namespace {

// The header of a .npy file held in `bytes`; file_size left 0.
NpyHeader ParseNpyHeader(const unsigned char* bytes, size_t size, const std::string& path) {
  if (size < kMagicSize + 4 || std::memcmp(bytes, kMagic, kMagicSize) != 0) {
    throw Error(path + " is not a .npy file (missing the \\x93NUMPY magic)");
  }
  const int major = bytes[6];
  const int minor = bytes[7];
  if ((major != 1 && major != 2 && major != 3) || minor != 0) {
    throw Error(path + ": unsupported .npy format version " + std::to_string(major) + "." +
                std::to_string(minor) + " (expected 1.0, 2.0 or 3.0)");
  }
  const int length_bytes = major == 1 ? 2 : 4;
  const size_t header_start = 8 + length_bytes;
  if (size < header_start) throw Error(path + ": truncated .npy header");
  const size_t header_len = ReadLittleEndian(bytes + 8, length_bytes);
  if (size < header_start + header_len) throw Error(path + ": truncated .npy header");
  // Version 3.0 only differs by allowing UTF-8 in the header (field names of structured
  // dtypes), which we reject anyway; the byte parser works on it unchanged.
  const std::string_view header(reinterpret_cast<const char*>(bytes) + header_start, header_len);

  const auto entries = HeaderParser(header, path).ParseDict();
  const HeaderValue* descr = nullptr;
  const HeaderValue* fortran = nullptr;
  const HeaderValue* shape_value = nullptr;
  for (const auto& [key, value] : entries) {
    if (key == "descr") descr = &value;
    if (key == "fortran_order") fortran = &value;
    if (key == "shape") shape_value = &value;
  }
  if (!descr || !fortran || !shape_value) {
    throw Error(path + ": .npy header lacks 'descr', 'fortran_order' or 'shape'");
  }
  if (descr->kind != HeaderValue::Kind::kString) {
    throw Error(path + " has a structured dtype (not supported; expected a plain numeric array)");
  }
  if (descr->text == "|O" || descr->text == "O" || descr->text == "<O" || descr->text == ">O") {
    throw Error(path +
                " is a pickled object array (not supported): save a plain numeric "
                "array instead, e.g. np.save(path, np.asarray(x, dtype=float))");
  }
  if (!ParseDType(descr->text)) {
    throw Error(path + ": unsupported dtype '" + descr->text +
                "' (expected float32/64, bool or (u)int8/16/32/64)");
  }
  if (fortran->kind != HeaderValue::Kind::kBool || shape_value->kind != HeaderValue::Kind::kTuple) {
    throw Error(path +
                ": malformed .npy header (fortran_order must be True/False and shape a "
                "tuple)");
  }
  // A hostile header may claim any shape: its size is checked before anything is allocated.
  CheckedNumElements(shape_value->ints, path + ": .npy header");
  NpyHeader h;
  h.descr = descr->text;
  h.fortran_order = fortran->flag;
  h.shape = shape_value->ints;
  h.data_offset = header_start + header_len;
  return h;
}

}  // namespace

NpyHeader ReadNpyHeader(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error("cannot open .npy file " + path);
  std::error_code ec;
  const uint64_t file_size = static_cast<uint64_t>(std::filesystem::file_size(path, ec));
  if (ec) throw Error("cannot read .npy file " + path + ": " + ec.message());
  // The prefix first, then exactly the header it announces (never more than the file holds: a
  // 2.0 header may announce 4 GiB).
  std::vector<unsigned char> bytes(12);
  in.read(reinterpret_cast<char*>(bytes.data()), 12);
  bytes.resize(static_cast<size_t>(in.gcount()));
  if (bytes.size() >= 10 && std::memcmp(bytes.data(), kMagic, kMagicSize) == 0) {
    const int length_bytes = bytes[6] == 1 ? 2 : 4;
    const size_t need = std::min<uint64_t>(
        file_size, 8 + length_bytes + ReadLittleEndian(bytes.data() + 8, length_bytes));
    if (need > bytes.size()) {
      const size_t had = bytes.size();
      bytes.resize(need);
      in.read(reinterpret_cast<char*>(bytes.data()) + had,
              static_cast<std::streamsize>(need - had));
      bytes.resize(had + static_cast<size_t>(in.gcount()));
    }
  }
  if (in.bad()) throw Error("cannot read .npy file " + path);
  NpyHeader header = ParseNpyHeader(bytes.data(), bytes.size(), path);
  header.file_size = file_size;
  return header;
}

Tensor ReadNpy(const std::string& path) {
  // The header first: the data size it implies is compared with the file's size before the data
  // is read or the tensor allocated.
  const NpyHeader header = ReadNpyHeader(path);
  const auto dtype = ParseDType(header.descr);
  const Shape& shape = header.shape;
  const int64_t count = NumElements(shape);  // checked by ReadNpyHeader
  const uint64_t need = static_cast<uint64_t>(count) * static_cast<uint64_t>(dtype->size);
  const uint64_t have = header.file_size - header.data_offset;
  if (have < need) {
    throw Error(path + " is truncated: shape " + FormatShape(shape) + " of '" + header.descr +
                "' needs " + std::to_string(need) + " data bytes, the file has " +
                std::to_string(have));
  }
  if (have > need) {
    throw Error(path + ": shape " + FormatShape(shape) + " of '" + header.descr + "' needs " +
                std::to_string(need) + " data bytes, the file has " + std::to_string(have) +
                " (the header disagrees with the file size)");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error("cannot open .npy file " + path);
  std::vector<unsigned char> bytes(static_cast<size_t>(need));
  in.seekg(static_cast<std::streamoff>(header.data_offset));
  in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(need));
  if (static_cast<uint64_t>(in.gcount()) != need) throw Error("cannot read .npy file " + path);

  Tensor tensor(shape);
  float* out = tensor.data();
  const unsigned char* data = bytes.data();
  if (!header.fortran_order || shape.size() < 2) {
    for (int64_t i = 0; i < count; ++i) out[i] = ElementAt(data + i * dtype->size, *dtype);
    return tensor;
  }
  // Fortran order: walk the C-order output with a multi-index and track the column-major
  // source offset (stride of dim k = product of dims before k).
  const size_t rank = shape.size();
  std::vector<int64_t> fstride(rank, 1);
  for (size_t k = 1; k < rank; ++k) fstride[k] = fstride[k - 1] * shape[k - 1];
  std::vector<int64_t> index(rank, 0);
  int64_t src = 0;
  for (int64_t i = 0; i < count; ++i) {
    out[i] = ElementAt(data + src * dtype->size, *dtype);
    for (size_t k = rank; k-- > 0;) {
      if (++index[k] < shape[k]) {
        src += fstride[k];
        break;
      }
      src -= (shape[k] - 1) * fstride[k];
      index[k] = 0;
    }
  }
  return tensor;
}

}  // namespace vprfilter
