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
endif()
