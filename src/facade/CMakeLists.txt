target_sources(vprfilter PRIVATE describer.cc place_database.cc place_database_file.cc localizer.cc
                                 match_pipeline.cc calibrate.cc sequence_evaluation.cc)
target_sources(vprfilter PRIVATE matches_on_ranks.cc)  # match --top-only over MPI ranks
target_sources(vprfilter PRIVATE store_database.cc)  # build-database --descriptors
target_sources(vprfilter PRIVATE evaluate_distances.cc)  # evaluate and vprfilter.evaluate
target_sources(vprfilter PRIVATE localize_images.cc)  # localize --images over MPI ranks
