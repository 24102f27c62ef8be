target_sources(vprfilter PRIVATE seqslam.cc sequence_json.cc sequence_matcher.cc
                                 trajectory_search.cc)
