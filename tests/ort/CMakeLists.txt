# ort_match_<family>: the engine against ONNX Runtime on models/export/'s architectures, small
# variants at two sizes, batches 1 and 8, descriptor and intermediates within 1e-4 of ORT
# (tests/ort/ort_match.py, docs/ort_match.md). Added from python/CMakeLists.txt: they run the
# build's Python module. They exit 77, shown as skipped, without python3-torch,
# python3-torchvision, python3-onnx, node, or ONNX Runtime in BUILD/ort (scripts/install_ort.sh,
# which scripts/test.sh runs).
set(VPRFILTER_ORT_MATCH_FAMILIES
    dinov2_vits14 dinov2_vitb14_reg vit_b_16 resnet50_gem resnet50_mixvpr dinov2_salad dinov2_boq
    vgg16_netvlad vgg16_netvlad_pca)
foreach(family IN LISTS VPRFILTER_ORT_MATCH_FAMILIES)
  add_test(NAME ort_match_${family}
           COMMAND ${Python_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/ort_match.py
                   --family ${family} --ort ${CMAKE_BINARY_DIR}/ort
                   --work ${CMAKE_CURRENT_BINARY_DIR}/${family}
                   --json ${CMAKE_CURRENT_BINARY_DIR}/${family}.json)
  set_tests_properties(ort_match_${family} PROPERTIES
    ENVIRONMENT
    "PYTHONPATH=${CMAKE_BINARY_DIR}/python;OMP_NUM_THREADS=1;ORT_THREADS=1;XDG_CACHE_HOME=${CMAKE_BINARY_DIR}/test_cache"
    SKIP_RETURN_CODE 77 TIMEOUT 300 LABELS ort_match)
  if(VPRFILTER_SANITIZER_PRELOAD)
    set_property(TEST ort_match_${family} APPEND PROPERTY ENVIRONMENT
                 ${VPRFILTER_SANITIZER_PRELOAD})
  endif()
endforeach()
