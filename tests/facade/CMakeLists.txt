vprfilter_add_test(facade/describer_test)
target_compile_definitions(describer_test PRIVATE VPRFILTER_CLI="$<TARGET_FILE:vprfilter_cli>")
add_dependencies(describer_test vprfilter_cli)
vprfilter_add_test(facade/place_database_test)
# SHA-256 to write a version 1 file by hand.
target_link_libraries(place_database_test PRIVATE OpenSSL::Crypto)
vprfilter_add_test(facade/localizer_test)
# Parity with `vprfilter match` and `localize` on Gardens Point (skipped without the shared data).
vprfilter_add_test(facade/gardens_point_parity_test)
find_package(OpenCVModules REQUIRED COMPONENTS videoio)
target_link_libraries(gardens_point_parity_test PRIVATE OpenCV::videoio)
target_compile_definitions(gardens_point_parity_test PRIVATE
  VPRFILTER_CLI="$<TARGET_FILE:vprfilter_cli>" VPRFILTER_MODELS_DIR="${PROJECT_SOURCE_DIR}/models")
add_dependencies(gardens_point_parity_test vprfilter_cli)
vprfilter_add_test(facade/match_pipeline_test)
vprfilter_add_test(facade/evaluate_distances_test)
vprfilter_add_test(facade/localize_images_test)
# Thread-safety claims under load; also built alone under ThreadSanitizer by
# scripts/check_sanitizers.sh (ctest -L concurrency).
vprfilter_add_test(facade/concurrency_test LABELS concurrency)
