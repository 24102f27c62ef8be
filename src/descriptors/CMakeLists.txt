target_sources(vprfilter PRIVATE descriptor.cc)
target_sources(vprfilter PRIVATE image_describer.cc)
target_sources(vprfilter PRIVATE descriptor_cache.cc)
target_sources(vprfilter PRIVATE pixel_descriptor.cc)  # SeqSLAM raw pixels (OpenSeqSLAM)
