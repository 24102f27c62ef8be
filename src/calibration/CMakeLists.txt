target_sources(vprfilter PRIVATE candidate_evaluators.cc filter_search.cc gradient_screen.cc greedy_search.cc
                                 soft_filter.cc soft_filter_objective.cc
                                 incremental_evaluator.cc joint_search.cc subnetwork.cc
                                 calibration_run.cc)
# Calibration sets, vote aggregation, calibrated filter files, MATLAB import, plots.
target_sources(vprfilter PRIVATE calibration_set.cc aggregation.cc calibrated_filter.cc
                                 random_filter.cc mat_filter_import.cc calibration_plots.cc)
