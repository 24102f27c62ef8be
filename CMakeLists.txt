cmake_minimum_required(VERSION 3.20)
project(vprfilter VERSION 0.2.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(VPRFILTER_BUILD_TESTS "Build the GoogleTest suite" ON)
option(VPRFILTER_BUILD_BENCH "Build the benchmarks" ON)
include(GNUInstallDirs)
# libvprfilter is a shared library, so everything linked into it (including the generated protobuf
# object library) is position-independent.
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
# Installed programs find libvprfilter.so in ../lib (relative, so the prefix can be moved).
set(CMAKE_INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")
# -DVPRFILTER_SANITIZE / -DVPRFILTER_FUZZ (after the rpath, which it extends).
include(cmake/Sanitize.cmake)

# Debian's dnnl-config.cmake insists on OpenCL headers (its GPU runtime); we only use the CPU
# engine, so locate the library directly instead of pulling in OpenCL development packages.
find_path(DNNL_INCLUDE_DIR oneapi/dnnl/dnnl.hpp REQUIRED)
find_library(DNNL_LIBRARY dnnl REQUIRED)
add_library(DNNL::dnnl UNKNOWN IMPORTED)
set_target_properties(DNNL::dnnl PROPERTIES IMPORTED_LOCATION ${DNNL_LIBRARY}
                                            INTERFACE_INCLUDE_DIRECTORIES ${DNNL_INCLUDE_DIR})
find_package(ONNX REQUIRED)
find_package(Protobuf REQUIRED)
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
# The library uses core, imgproc and imgcodecs (public: preprocessing.h includes opencv2/core.hpp);
# dnn is only a reference implementation for tests and benchmarks (OpenCV::dnn, never linked into
# the library).
set(VPRFILTER_OPENCV_MODULES core imgproc imgcodecs)
set(VPRFILTER_OPENCV_EXTRA_MODULES)
if(VPRFILTER_BUILD_TESTS OR VPRFILTER_BUILD_BENCH)
  set(VPRFILTER_OPENCV_EXTRA_MODULES dnn)
endif()
find_package(OpenCVModules REQUIRED COMPONENTS ${VPRFILTER_OPENCV_MODULES}
                                               ${VPRFILTER_OPENCV_EXTRA_MODULES})
find_package(nlohmann_json REQUIRED)
find_package(CLI11 REQUIRED)
find_package(fmt REQUIRED)
find_package(OpenMP REQUIRED)
find_package(Threads REQUIRED)
# SHA-256 of model files (filter model identity) and the authors' MATLAB filter files (calibration).
find_package(OpenSSL REQUIRED)
# zlib: the structural check of compressed MATLAB variables before matio reads them.
find_package(ZLIB REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(MATIO REQUIRED IMPORTED_TARGET matio)
# FAISS (Debian libfaiss-dev 1.7.3): approximate place indexes (docs/index.md). Debian ships a static
# libfaiss.a with a CMake package (target `faiss`, linking OpenMP and the netlib BLAS/LAPACK).
find_package(faiss 1.7 CONFIG REQUIRED)

# Warnings apply to our own targets only (generated protobuf code is compiled without them).
set(VPRFILTER_WARNINGS -Wall -Wextra)

add_library(vprfilter SHARED)
add_library(vprfilter::vprfilter ALIAS vprfilter)
# SONAME libvprfilter.so.0.1: before 1.0 every minor version may change the ABI.
set_target_properties(vprfilter PROPERTIES
  VERSION ${PROJECT_VERSION}
  SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR}
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib
  EXPORT_NAME vprfilter)
target_include_directories(vprfilter PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                            $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
                                     PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_compile_options(vprfilter PRIVATE ${VPRFILTER_WARNINGS})
target_compile_features(vprfilter PUBLIC cxx_std_20)
# The default location of the shared data is ../shared relative to the repository root.
target_compile_definitions(vprfilter PRIVATE
  VPRFILTER_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}"
  VPRFILTER_VERSION="${PROJECT_VERSION}")
target_link_libraries(vprfilter
  PUBLIC OpenCV::core OpenCV::imgproc OpenCV::imgcodecs nlohmann_json::nlohmann_json fmt::fmt
  PRIVATE DNNL::dnnl onnx_proto protobuf::libprotobuf OpenMP::OpenMP_CXX Threads::Threads)
target_link_libraries(vprfilter PRIVATE OpenSSL::Crypto PkgConfig::MATIO ZLIB::ZLIB faiss)
# libfaiss.a goes into libvprfilter.so as an internal detail: none of its symbols are exported, so
# a program that links its own FAISS (bench/exact_search_bench) gets no clashes.
target_link_options(vprfilter PRIVATE "LINKER:--exclude-libs,libfaiss.a")

add_subdirectory(src)
add_subdirectory(tools)
if(VPRFILTER_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(VPRFILTER_BUILD_BENCH)
  add_subdirectory(bench)
endif()

# Python module (python/): built when pybind11 is found unless VPRFILTER_BUILD_PYTHON=OFF. The
# interpreter defaults to Debian's /usr/bin/python3 (where python3-numpy and python3-pybind11
# live); a pyenv `python3` earlier on PATH usually lacks numpy. -DPython_EXECUTABLE=... overrides.
if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python interpreter of the module and its tests")
endif()
find_package(Python 3.9 COMPONENTS Interpreter Development.Module)
set(pybind11_FOUND FALSE)
if(Python_FOUND)
  set(PYBIND11_FINDPYTHON ON)
  find_package(pybind11 2.10 CONFIG QUIET)
endif()
option(VPRFILTER_BUILD_PYTHON "Build the Python module (needs Python and pybind11)" ${pybind11_FOUND})
if(VPRFILTER_BUILD_PYTHON)
  if(NOT pybind11_FOUND)
    message(FATAL_ERROR "VPRFILTER_BUILD_PYTHON is ON but Python ${Python_EXECUTABLE} with "
                        "pybind11 was not found (Debian: pybind11-dev python3-dev)")
  endif()
  add_subdirectory(python)
endif()

# cmake --install: headers, libvprfilter.so, the CLI, CMake package files and vprfilter.pc.
include(cmake/Install.cmake)
