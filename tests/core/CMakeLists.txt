vprfilter_add_test(core/tensor_test)
vprfilter_add_test(core/npy_test)
vprfilter_add_test(core/atomic_file_test)
vprfilter_add_test(core/input_limits_test)
