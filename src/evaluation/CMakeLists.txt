target_sources(vprfilter PRIVATE ground_truth.cc ground_truth_files.cc ground_truth_gps.cc
                                 csv_table.cc place_matching.cc pr_curves.cc metrics.cc)
# Ground-truth sources by kind and the files match/evaluate write.
target_sources(vprfilter PRIVATE ground_truth_source.cc evaluation_outputs.cc)
# Reports: PNG pictures and one self-contained report.html.
target_sources(vprfilter PRIVATE report.cc report_html.cc report_pr.cc report_images.cc)
# Paired comparison of two methods on the same queries (bootstrap intervals, McNemar).
target_sources(vprfilter PRIVATE paired_comparison.cc)
