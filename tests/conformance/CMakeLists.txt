# ONNX's backend node tests (Debian libonnx-testdata) through the importer and engine
# (docs/onnx_conformance.md). Both tests exit 77, shown as skipped, without the test data.
set(VPRFILTER_NODE_TEST_DIR /usr/share/libonnx-testdata/data/node CACHE PATH
    "ONNX's backend node tests (Debian libonnx-testdata)")
add_executable(onnx_conformance_runner runner_main.cc node_test.cc conformance_report.cc)
target_link_libraries(onnx_conformance_runner PRIVATE vprfilter onnx_proto protobuf::libprotobuf)
target_compile_options(onnx_conformance_runner PRIVATE ${VPRFILTER_WARNINGS})
target_compile_definitions(onnx_conformance_runner PRIVATE
  VPRFILTER_CONFORMANCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}"
  VPRFILTER_NODE_TEST_DIR="${VPRFILTER_NODE_TEST_DIR}")

# Every node test whose ops are all claimed (claimed_ops.txt) must pass, be excluded, or be
# refused for a known limit (known_limits.txt).
add_test(NAME onnx_conformance COMMAND onnx_conformance_runner --gate)
# docs/onnx_conformance.md must be what the runner writes over the claimed and table ops.
add_test(NAME onnx_conformance_table
         COMMAND onnx_conformance_runner --check-table ${PROJECT_SOURCE_DIR}/docs/onnx_conformance.md)
set_tests_properties(onnx_conformance onnx_conformance_table PROPERTIES
  SKIP_RETURN_CODE 77 TIMEOUT 900 ENVIRONMENT "OMP_NUM_THREADS=1")
