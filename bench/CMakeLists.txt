# Benchmarks: standalone programs printing tables (see docs/benchmarks.md).
add_library(vprfilter_bench_support STATIC bench_support.cc)
target_link_libraries(vprfilter_bench_support PUBLIC vprfilter DNNL::dnnl)
# OpenCV's dnn module is the speed and accuracy reference; the library never links it.
target_link_libraries(vprfilter_bench_support PUBLIC OpenCV::dnn)
target_compile_options(vprfilter_bench_support PRIVATE ${VPRFILTER_WARNINGS})

add_executable(describe_bench describe_bench.cc)
target_link_libraries(describe_bench PRIVATE vprfilter_bench_support)
target_compile_options(describe_bench PRIVATE ${VPRFILTER_WARNINGS})

add_executable(calibration_bench calibration_bench.cc)
target_link_libraries(calibration_bench PRIVATE vprfilter_bench_support OpenMP::OpenMP_CXX)
target_compile_options(calibration_bench PRIVATE ${VPRFILTER_WARNINGS})

add_executable(evaluation_bench evaluation_bench.cc)
target_link_libraries(evaluation_bench PRIVATE vprfilter)
target_compile_options(evaluation_bench PRIVATE ${VPRFILTER_WARNINGS})

add_executable(matching_bench matching_bench.cc)
target_link_libraries(matching_bench PRIVATE vprfilter)
target_compile_options(matching_bench PRIVATE ${VPRFILTER_WARNINGS})

add_executable(localize_bench localize_bench.cc)
target_link_libraries(localize_bench PRIVATE vprfilter_bench_support)
target_compile_definitions(localize_bench PRIVATE VPRFILTER_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_compile_options(localize_bench PRIVATE ${VPRFILTER_WARNINGS})

# C++ side of bench/python_overhead.py.
add_executable(describer_call_bench describer_call_bench.cc)
target_link_libraries(describer_call_bench PRIVATE vprfilter_bench_support)
target_compile_options(describer_call_bench PRIVATE ${VPRFILTER_WARNINGS})

add_executable(sequence_bench sequence_bench.cc)
target_link_libraries(sequence_bench PRIVATE vprfilter)
target_compile_options(sequence_bench PRIVATE ${VPRFILTER_WARNINGS})

# The exact-path decision: ours against FAISS IndexFlatIP (links its own FAISS copy and oneDNN).
add_executable(exact_search_bench exact_search_bench.cc)
target_link_libraries(exact_search_bench PRIVATE vprfilter faiss DNNL::dnnl ${CMAKE_DL_LIBS})
target_compile_options(exact_search_bench PRIVATE ${VPRFILTER_WARNINGS})

# Approximate indexes at scale (docs/benchmarks.md, "index_bench").
add_executable(index_bench index_bench.cc)
target_link_libraries(index_bench PRIVATE vprfilter)
target_compile_options(index_bench PRIVATE ${VPRFILTER_WARNINGS})
# Memory of a loaded database, exact and with an index (docs/benchmarks.md).
add_executable(database_memory_bench database_memory_bench.cc)
target_link_libraries(database_memory_bench PRIVATE vprfilter)
target_compile_options(database_memory_bench PRIVATE ${VPRFILTER_WARNINGS})

add_executable(descriptor_store_bench descriptor_store_bench.cc)
target_link_libraries(descriptor_store_bench PRIVATE vprfilter)
target_compile_options(descriptor_store_bench PRIVATE ${VPRFILTER_WARNINGS})

# MPI calibration through the CLI binary (1 rank x 2 threads vs 2 ranks x 1 thread).
add_executable(mpi_calibration_bench mpi_calibration_bench.cc)
target_link_libraries(mpi_calibration_bench PRIVATE vprfilter)
target_compile_definitions(mpi_calibration_bench PRIVATE VPRFILTER_CLI="$<TARGET_FILE:vprfilter_cli>")
add_dependencies(mpi_calibration_bench vprfilter_cli)
target_compile_options(mpi_calibration_bench PRIVATE ${VPRFILTER_WARNINGS})

# Our forward pass on an ONNX model, against ONNX Runtime's in bench/ort_compare.sh.
add_executable(onnx_forward_bench onnx_forward_bench.cc)
target_link_libraries(onnx_forward_bench PRIVATE vprfilter)
target_compile_options(onnx_forward_bench PRIVATE ${VPRFILTER_WARNINGS})
