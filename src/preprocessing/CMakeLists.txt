target_sources(vprfilter PRIVATE fast_decode.cc image_folder.cc preprocessing.cc)
