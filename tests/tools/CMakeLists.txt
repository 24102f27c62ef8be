vprfilter_add_test(tools/cli_test)
target_compile_definitions(cli_test PRIVATE VPRFILTER_CLI="$<TARGET_FILE:vprfilter_cli>")
add_dependencies(cli_test vprfilter_cli)
vprfilter_add_test(tools/match_evaluate_test)
target_compile_definitions(match_evaluate_test PRIVATE VPRFILTER_CLI="$<TARGET_FILE:vprfilter_cli>"
                                                   VPRFILTER_MODELS_DIR="${PROJECT_SOURCE_DIR}/models")
add_dependencies(match_evaluate_test vprfilter_cli)
# The CLI's field -> flag mapping, compiled from its source.
vprfilter_add_test(tools/option_binding_test)
target_sources(option_binding_test PRIVATE ${PROJECT_SOURCE_DIR}/tools/vprfilter/option_binding.cc)
target_include_directories(option_binding_test PRIVATE ${PROJECT_SOURCE_DIR}/tools/vprfilter)
target_link_libraries(option_binding_test PRIVATE CLI11::CLI11)
