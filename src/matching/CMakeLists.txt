target_sources(vprfilter PRIVATE cosine_distance.cc)
target_sources(vprfilter PRIVATE top_matches.cc)
# The distance kinds (cosine | sad) and the SAD kernel of the seqslam-pixels descriptors.
target_sources(vprfilter PRIVATE distance.cc sad_distance.cc)
