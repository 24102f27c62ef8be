# Finds the OpenCV modules we use from their Debian -dev packages. OpenCVConfig.cmake ships only in
# the libopencv-dev meta package, which pulls in every OpenCV module (GUI, video, ...); we install
# just the modules we use (core, imgproc, imgcodecs; dnn for tests and benchmarks), so locate headers and libraries directly.
# Defines the imported targets OpenCV::<module> and OpenCV_LIBS.
find_path(OpenCV_INCLUDE_DIR opencv2/core.hpp PATH_SUFFIXES opencv4 REQUIRED)
# cvconfig.h lives in the multiarch include folder on Debian.
find_path(OpenCV_CONFIG_INCLUDE_DIR opencv2/cvconfig.h
          PATHS /usr/include/${CMAKE_LIBRARY_ARCHITECTURE}/opencv4 PATH_SUFFIXES opencv4)
set(OpenCV_LIBS "")
foreach(module IN LISTS OpenCVModules_FIND_COMPONENTS)
  find_library(OpenCV_${module}_LIBRARY opencv_${module} REQUIRED)
  list(APPEND OpenCV_LIBS OpenCV::${module})
  # A second find (e.g. vprfilterConfig.cmake after the consumer's own) reuses the target.
  if(TARGET OpenCV::${module})
    continue()
  endif()
  add_library(OpenCV::${module} SHARED IMPORTED)
  set(include_dirs ${OpenCV_INCLUDE_DIR})
  if(OpenCV_CONFIG_INCLUDE_DIR)
    list(APPEND include_dirs ${OpenCV_CONFIG_INCLUDE_DIR})
  endif()
  set_target_properties(OpenCV::${module} PROPERTIES
    IMPORTED_LOCATION ${OpenCV_${module}_LIBRARY}
    INTERFACE_INCLUDE_DIRECTORIES "${include_dirs}")
endforeach()
set(OpenCVModules_FOUND TRUE)
