target_sources(vprfilter PRIVATE experiment.cc experiment_charts.cc experiment_config.cc
                                 experiment_outputs.cc sequence_rows.cc test_set.cc)
# Comparison rows ("baselines": other models and layers, external descriptors, raw pixels).
target_sources(vprfilter PRIVATE experiment_baselines.cc)
# The paired comparisons of the rows and the results table they appear in.
target_sources(vprfilter PRIVATE row_comparisons.cc experiment_table.cc)
