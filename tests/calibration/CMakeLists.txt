vprfilter_add_test(calibration/filter_search_test)
# Calibration sets, aggregation, calibrated filter files, MATLAB import, plots, their CLI commands.
vprfilter_add_test(calibration/calibration_set_test)
vprfilter_add_test(calibration/aggregation_test)
vprfilter_add_test(calibration/calibration_variants_test)
vprfilter_add_test(calibration/calibrated_filter_test)
vprfilter_add_test(calibration/mat_filter_import_test)
# The import test writes small synthetic .mat files itself.
target_link_libraries(mat_filter_import_test PRIVATE PkgConfig::MATIO)
vprfilter_add_test(calibration/calibration_plots_test)
vprfilter_add_test(calibration/calibration_cli_test)
target_compile_definitions(calibration_cli_test PRIVATE VPRFILTER_CLI="$<TARGET_FILE:vprfilter_cli>")
add_dependencies(calibration_cli_test vprfilter_cli)
vprfilter_add_test(calibration/calibrate_command_test)
target_compile_definitions(calibrate_command_test PRIVATE VPRFILTER_CLI="$<TARGET_FILE:vprfilter_cli>")
add_dependencies(calibrate_command_test vprfilter_cli)
target_link_libraries(filter_search_test PRIVATE OpenMP::OpenMP_CXX)
vprfilter_add_test(calibration/screened_search_test)
# The screen's estimates are checked against the naive reference layers and their gradients.
target_sources(screened_search_test PRIVATE ${PROJECT_SOURCE_DIR}/tests/network/reference_gradients.cc
                                            ${PROJECT_SOURCE_DIR}/tests/network/reference_layers.cc)
target_include_directories(screened_search_test PRIVATE ${PROJECT_SOURCE_DIR}/tests/network)
vprfilter_add_test(calibration/non_finite_calibration_test)
# The exact search on a tiny ViT's token tensors and through a tiny ResNet's residual blocks.
vprfilter_add_test(calibration/token_search_test)
target_include_directories(token_search_test PRIVATE ${PROJECT_SOURCE_DIR}/tests/network)
# The soft filter's gradients against finite differences on CNN, ResNet and ViT tails.
vprfilter_add_test(calibration/soft_filter_test)
target_sources(soft_filter_test PRIVATE ${PROJECT_SOURCE_DIR}/tests/network/reference_gradients.cc
                                        ${PROJECT_SOURCE_DIR}/tests/network/reference_layers.cc)
target_include_directories(soft_filter_test PRIVATE ${PROJECT_SOURCE_DIR}/tests/network)
