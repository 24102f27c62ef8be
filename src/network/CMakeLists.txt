target_sources(vprfilter PRIVATE exec_graph.cc exec_graph_fusions.cc execution_plan.cc input_gradient.cc
                                 input_gradient_transformer.cc input_gradient_elementwise.cc
                                 layer_geometry.cc network.cc network_def.cc non_finite_weights.cc token_layout.cc
                                 ops_cnn.cc ops_elementwise.cc ops_reduce.cc ops_tensor.cc ops_transformer.cc
                                 plan_builder.cc
                                 random_weights.cc)
