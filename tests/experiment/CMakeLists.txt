vprfilter_add_test(experiment/experiment_test)
# The `experiment` command's progress lines.
target_compile_definitions(experiment_test PRIVATE VPRFILTER_CLI="$<TARGET_FILE:vprfilter_cli>")
add_dependencies(experiment_test vprfilter_cli)
vprfilter_add_test(experiment/nordland_config_test)
target_compile_definitions(nordland_config_test PRIVATE
  VPRFILTER_CONFIGS_DIR="${PROJECT_SOURCE_DIR}/configs")
vprfilter_add_test(experiment/sequence_rows_test)
vprfilter_add_test(experiment/experiment_baselines_test)
target_compile_definitions(experiment_baselines_test PRIVATE
  VPRFILTER_CLI="$<TARGET_FILE:vprfilter_cli>")
add_dependencies(experiment_baselines_test vprfilter_cli)
