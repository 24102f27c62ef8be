vprfilter_add_test(evaluation/ground_truth_test)
# The test writes small .mat files itself.
target_link_libraries(ground_truth_test PRIVATE PkgConfig::MATIO)
vprfilter_add_test(evaluation/ground_truth_source_test)
vprfilter_add_test(evaluation/place_matching_test)
vprfilter_add_test(evaluation/metrics_test)
vprfilter_add_test(evaluation/report_test)
vprfilter_add_test(evaluation/paired_comparison_test)
