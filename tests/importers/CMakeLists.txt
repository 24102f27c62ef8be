# vprfilter_add_test(importers/<name>_test)
vprfilter_add_test(importers/caffe_importer_test)
vprfilter_add_test(importers/onnx_importer_test)
# The test builds ModelProtos in code, so it needs the ONNX protobuf classes itself.
target_link_libraries(onnx_importer_test PRIVATE onnx_proto protobuf::libprotobuf)
vprfilter_add_test(importers/caffe_limits_test)
vprfilter_add_test(importers/onnx_limits_test)
target_link_libraries(onnx_limits_test PRIVATE onnx_proto protobuf::libprotobuf)
