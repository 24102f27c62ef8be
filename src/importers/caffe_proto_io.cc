#include "importers/caffe_proto_io.h"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/tokenizer.h>
#include <google/protobuf/io/zero_copy_stream_impl.h>
#include <google/protobuf/text_format.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>

#include "vprfilter/core/error.h"

namespace vprfilter::caffe_io {
namespace {

// Collects the first syntax error with its position; protobuf would otherwise log it to stderr
// and report only "failed".
class FirstErrorCollector : public google::protobuf::io::ErrorCollector {
 public:
  void AddError(int line, google::protobuf::io::ColumnNumber column,
                const std::string& message) override {
    if (!error_.empty()) return;
    // protobuf counts from 0; editors count from 1.
    error_ = std::to_string(line + 1) + ":" + std::to_string(column + 1) + ": " + message;
  }
  // Warnings are the skipped unknown (training-only) fields: expected, not worth a message.
  void AddWarning(int, google::protobuf::io::ColumnNumber, const std::string&) override {}

  const std::string& error() const { return error_; }

 private:
  std::string error_;
};

[[noreturn]] void ThrowCannotOpen(const std::string& path, const char* what) {
  throw Error(std::string("cannot open ") + what + " " + path + ": " + std::strerror(errno));
}

}  // namespace

caffe_pb::NetParameter ReadPrototxt(const std::string& path) {
  std::ifstream in(path);
  if (!in) ThrowCannotOpen(path, "Caffe prototxt");
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw Error("cannot read Caffe prototxt " + path);

  FirstErrorCollector errors;
  google::protobuf::TextFormat::Parser parser;
  parser.AllowUnknownField(true);
  parser.RecordErrorsTo(&errors);
  caffe_pb::NetParameter net;
  if (!parser.ParseFromString(text.str(), &net)) {
    throw Error(path + ":" + (errors.error().empty() ? "parse error" : errors.error()) +
                " (expected a Caffe text prototxt)");
  }
  return net;
}

void ReadBinaryProto(const std::string& path, const char* what,
                     google::protobuf::Message* message) {
  std::ifstream in(path, std::ios::binary);
  if (!in) ThrowCannotOpen(path, what);
  google::protobuf::io::IstreamInputStream raw(&in);
  google::protobuf::io::CodedInputStream coded(&raw);
  // The default limit (64 MiB in older protobuf releases) is below the size of models such as
  // VGG or HybridNet; protobuf cannot address more than 2 GiB in any case.
  coded.SetTotalBytesLimit(std::numeric_limits<int>::max());
  if (!message->ParseFromCodedStream(&coded) || !coded.ConsumedEntireMessage() || in.bad()) {
    throw Error(std::string("cannot parse ") + what + " " + path +
                ": the file is truncated, corrupt or not a binary " +
                message->GetDescriptor()->name() + " (or larger than 2 GiB)");
  }
}

Shape BlobShapeOf(const caffe_pb::BlobProto& blob) {
  if (blob.has_shape()) return Shape(blob.shape().dim().begin(), blob.shape().dim().end());
  return {blob.num(), blob.channels(), blob.height(), blob.width()};
}

int64_t BlobValueCount(const caffe_pb::BlobProto& blob) {
  return blob.data_size() > 0 || blob.double_data_size() == 0 ? blob.data_size()
                                                              : blob.double_data_size();
}

std::vector<float> BlobValues(const caffe_pb::BlobProto& blob) {
  if (blob.data_size() > 0 || blob.double_data_size() == 0) {
    return std::vector<float>(blob.data().begin(), blob.data().end());
  }
  std::vector<float> values(blob.double_data_size());
  for (int i = 0; i < blob.double_data_size(); ++i) {
    values[i] = static_cast<float>(blob.double_data(i));
  }
  return values;
}

void TensorToBlob(const Tensor& tensor, caffe_pb::BlobProto* blob) {
  for (int64_t d : tensor.shape()) blob->mutable_shape()->add_dim(d);
  blob->mutable_data()->Assign(tensor.values().begin(), tensor.values().end());
}

}  // namespace vprfilter::caffe_io
