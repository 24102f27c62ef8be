target_sources(vprfilter PRIVATE exec_graph.cc execution_plan.cc input_gradient.cc
                                 layer_geometry.cc network.cc network_def.cc non_finite_weights.cc
                                 random_weights.cc)
