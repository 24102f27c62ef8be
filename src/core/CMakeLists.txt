target_sources(vprfilter PRIVATE atomic_file.cc index_range.cc json_file.cc npy.cc paths.cc tensor.cc)
# Read-only file mappings (descriptor store shards, place database files).
target_sources(vprfilter PRIVATE mapped_file.cc)
# Internal drawing helpers of the PNG plots (calibration plots, evaluation reports).
target_sources(vprfilter PRIVATE plot_canvas.cc)
# Structural check of MATLAB v5 files before matio reads them (ground truth, the MATLAB filter).
target_sources(vprfilter PRIVATE mat_file_check.cc)
