#pragma once

// Private to the Caffe importer: reading Caffe's protobuf files and the blobs inside them.

#include <google/protobuf/message.h>

#include <string>
#include <vector>

#include "caffe.pb.h"
#include "vprfilter/core/tensor.h"

namespace vprfilter::caffe_io {

// Parses a text deploy.prototxt. Fields this schema does not know (training settings such as
// weight_filler or param {}) are skipped. Throws Error "<path>:<line>:<column>: <message>" on a
// syntax error or a field of the wrong type.
caffe_pb::NetParameter ReadPrototxt(const std::string& path);

// Parses a binary protobuf file (a .caffemodel NetParameter or a .binaryproto BlobProto) of any
// size up to 2 GiB. Throws Error naming the file and `what` (e.g. "Caffe model") when the file
// cannot be read, is truncated or is not such a message.
void ReadBinaryProto(const std::string& path, const char* what, google::protobuf::Message* message);

// The blob's shape: BlobShape when present, else the legacy num/channels/height/width (with the
// leading 1s of the legacy 4-D form kept).
Shape BlobShapeOf(const caffe_pb::BlobProto& blob);

// How many values the blob holds (in `data`, or `double_data` when `data` is empty), without
// copying them: compared with the shape before anything is allocated.
int64_t BlobValueCount(const caffe_pb::BlobProto& blob);

// The blob's values as float, from `data` or (for double-precision models) `double_data`.
std::vector<float> BlobValues(const caffe_pb::BlobProto& blob);

// Fills `blob` with `tensor`'s shape (BlobShape) and values.
void TensorToBlob(const Tensor& tensor, caffe_pb::BlobProto* blob);

}  // namespace vprfilter::caffe_io
