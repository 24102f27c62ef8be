# -DVPRFILTER_SANITIZE=address,undefined (or thread): every target of the project, the library,
# tests, tools and fuzz targets, built with those sanitizers. Errors stop the program
# (-fno-sanitize-recover), so a report is a failing test. scripts/check_sanitizers.sh uses it.
set(VPRFILTER_SANITIZE "" CACHE STRING
    "Sanitizers for every target: a comma-separated list of address, undefined, thread (empty: none)")
if(VPRFILTER_SANITIZE)
  string(REPLACE "," ";" vprfilter_sanitizers "${VPRFILTER_SANITIZE}")
  foreach(s IN LISTS vprfilter_sanitizers)
    if(NOT s MATCHES "^(address|undefined|thread)$")
      message(FATAL_ERROR "VPRFILTER_SANITIZE: '${s}' is not one of address, undefined, thread")
    endif()
  endforeach()
  if("thread" IN_LIST vprfilter_sanitizers AND "address" IN_LIST vprfilter_sanitizers)
    message(FATAL_ERROR "VPRFILTER_SANITIZE: thread and address cannot be combined")
  endif()
  # Frame pointers for the reports' stacks; the build type gives the optimisation and -g
  # (scripts/check_sanitizers.sh uses RelWithDebInfo: the tests' sizes need an optimised build).
  add_compile_options(-fsanitize=${VPRFILTER_SANITIZE} -fno-sanitize-recover=all
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${VPRFILTER_SANITIZE})
  # Programs we do not build (Debian's python3 loading the module) need the sanitizer's runtime
  # preloaded, and every program of ours must then use that same shared runtime: gcc's is shared
  # anyway; clang's is static unless -shared-libsan, whose folder goes into the build rpath.
  if("thread" IN_LIST vprfilter_sanitizers)
    set(vprfilter_runtime tsan)
  elseif("address" IN_LIST vprfilter_sanitizers)
    set(vprfilter_runtime asan)
  else()
    set(vprfilter_runtime ubsan_standalone)
  endif()
  if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    # (Not for thread: clang 14's shared ThreadSanitizer runtime crashes at startup; its programs
    # link the static one and the library's references resolve to it.)
    if(NOT vprfilter_runtime STREQUAL "tsan")
      add_link_options(-shared-libsan)
    endif()
    set(vprfilter_runtime_file libclang_rt.${vprfilter_runtime}-x86_64.so)
  elseif(vprfilter_runtime STREQUAL "ubsan_standalone")
    set(vprfilter_runtime_file libubsan.so)
  else()
    set(vprfilter_runtime_file lib${vprfilter_runtime}.so)
  endif()
  execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=${vprfilter_runtime_file}
                  OUTPUT_VARIABLE vprfilter_runtime_path OUTPUT_STRIP_TRAILING_WHITESPACE)
  if(NOT IS_ABSOLUTE "${vprfilter_runtime_path}" OR NOT EXISTS "${vprfilter_runtime_path}")
    message(FATAL_ERROR "VPRFILTER_SANITIZE: the compiler has no ${vprfilter_runtime_file} "
                        "(Debian: libclang-rt-14-dev for clang)")
  endif()
  get_filename_component(vprfilter_runtime_dir "${vprfilter_runtime_path}" DIRECTORY)
  list(APPEND CMAKE_BUILD_RPATH "${vprfilter_runtime_dir}")
  list(APPEND CMAKE_INSTALL_RPATH "${vprfilter_runtime_dir}")  # the installed CLI of the tests
  # The environment of tests that run python3 (python/CMakeLists.txt); CPython frees not all of
  # its memory at exit by design, so leak checking is off there.
  set(VPRFILTER_SANITIZER_RUNTIME "${vprfilter_runtime_path}")
  set(VPRFILTER_SANITIZER_PRELOAD "LD_PRELOAD=${vprfilter_runtime_path}")
  if(vprfilter_runtime STREQUAL "asan")
    list(APPEND VPRFILTER_SANITIZER_PRELOAD "ASAN_OPTIONS=halt_on_error=1:detect_leaks=0")
  endif()
endif()

# -DVPRFILTER_FUZZ=ON (clang only): the fuzz targets of tests/fuzz become libFuzzer programs, and
# every target is compiled with libFuzzer's coverage so that the fuzzer sees inside the library.
option(VPRFILTER_FUZZ "Build tests/fuzz as libFuzzer targets (clang)" OFF)
if(VPRFILTER_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "VPRFILTER_FUZZ needs clang (CXX=clang++), not ${CMAKE_CXX_COMPILER_ID}")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
  # libFuzzer (with its main) is linked as a plain archive rather than by -fsanitize=fuzzer, whose
  # driver puts libstdc++ before the shared sanitizer runtime, which must come first.
  execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=libclang_rt.fuzzer-x86_64.a
                  OUTPUT_VARIABLE VPRFILTER_FUZZER_LIBRARY OUTPUT_STRIP_TRAILING_WHITESPACE)
  if(NOT IS_ABSOLUTE "${VPRFILTER_FUZZER_LIBRARY}" OR NOT EXISTS "${VPRFILTER_FUZZER_LIBRARY}")
    message(FATAL_ERROR "VPRFILTER_FUZZ: clang has no libFuzzer (Debian: libclang-rt-14-dev)")
  endif()
endif()
