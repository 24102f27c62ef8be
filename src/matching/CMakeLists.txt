target_sources(vprfilter PRIVATE cosine_distance.cc)
target_sources(vprfilter PRIVATE top_matches.cc candidate_quality.cc)
# The distance kinds (cosine | sad) and the SAD kernel of the seqslam-pixels descriptors.
target_sources(vprfilter PRIVATE distance.cc sad_distance.cc)
# Approximate search: FAISS indexes (docs/index.md), FAISS's GEMM routed to oneDNN.
target_sources(vprfilter PRIVATE place_index.cc faiss_index_check.cc faiss_stream_check.cc
                                 indexed_top_matches.cc faiss_blas.cc)
