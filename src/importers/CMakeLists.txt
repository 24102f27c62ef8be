# Caffe: our own subset of caffe.proto, compiled by protoc into the build folder. The generated
# code is an object library of its own so that it builds without our warning flags; its folder is
# a SYSTEM include directory so that the generated header does not trigger them in our sources.
protobuf_generate(LANGUAGE cpp OUT_VAR VPRFILTER_CAFFE_PROTO_SRCS PROTOS caffe.proto
                  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
add_library(vprfilter_caffe_proto OBJECT ${VPRFILTER_CAFFE_PROTO_SRCS})
target_include_directories(vprfilter_caffe_proto SYSTEM PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(vprfilter_caffe_proto PUBLIC protobuf::libprotobuf)
target_link_libraries(vprfilter PRIVATE vprfilter_caffe_proto)
target_sources(vprfilter PRIVATE caffe_importer.cc caffe_proto_io.cc caffe_weights.cc)
# ONNX: parsed with Debian's libonnx-dev generated protobuf classes (onnx_proto, linked at top
# level, which brings ONNX_ML=1 and ONNX_NAMESPACE=onnx); no onnx checker/shape inference.
target_sources(vprfilter PRIVATE onnx_importer.cc onnx_values.cc onnx_constant_folding.cc
                                 onnx_layers.cc onnx_tensor_layers.cc onnx_transformer_layers.cc
                                 onnx_slice_layers.cc onnx_resize.cc onnx_einsum.cc
                                 onnx_tile_range.cc)
