# cmake --install rules: headers (include/vprfilter/**), libvprfilter.so, the vprfilter CLI, the
# CMake package (find_package(vprfilter CONFIG) -> vprfilter::vprfilter) and vprfilter.pc.
# Every installed path is relative to the prefix, so `cmake --install build --prefix DIR` and
# DESTDIR both work without reconfiguring.
include(CMakePackageConfigHelpers)

set(VPRFILTER_INSTALL_CMAKEDIR ${CMAKE_INSTALL_LIBDIR}/cmake/vprfilter)

install(TARGETS vprfilter EXPORT vprfilterTargets
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(TARGETS vprfilter_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY ${PROJECT_SOURCE_DIR}/include/vprfilter
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
        FILES_MATCHING PATTERN "*.h" PATTERN "*.hpp")

install(EXPORT vprfilterTargets NAMESPACE vprfilter:: DESTINATION ${VPRFILTER_INSTALL_CMAKEDIR})
configure_package_config_file(${CMAKE_CURRENT_LIST_DIR}/vprfilterConfig.cmake.in
                              ${CMAKE_CURRENT_BINARY_DIR}/vprfilterConfig.cmake
                              INSTALL_DESTINATION ${VPRFILTER_INSTALL_CMAKEDIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/vprfilterConfigVersion.cmake
                                 VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/vprfilterConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/vprfilterConfigVersion.cmake
              # The config finds OpenCV with the same finder (Debian ships no OpenCVConfig.cmake
              # without the libopencv-dev meta package).
              ${CMAKE_CURRENT_LIST_DIR}/FindOpenCVModules.cmake
        DESTINATION ${VPRFILTER_INSTALL_CMAKEDIR})

# vprfilter.pc: the prefix is computed from the file's own location (${pcfiledir}), so the file is
# right wherever the tree is installed. Debian has no opencv4.pc without libopencv-dev, so the
# OpenCV include folders (-isystem, as CMake treats imported targets) and libraries are written
# out instead of a Requires entry.
file(RELATIVE_PATH VPRFILTER_PC_PREFIX_FROM_PCFILEDIR
     /prefix/${CMAKE_INSTALL_LIBDIR}/pkgconfig /prefix)
string(REGEX REPLACE "/$" "" VPRFILTER_PC_PREFIX_FROM_PCFILEDIR
       "${VPRFILTER_PC_PREFIX_FROM_PCFILEDIR}")
set(VPRFILTER_PC_OPENCV_CFLAGS "-isystem ${OpenCV_INCLUDE_DIR}")
if(OpenCV_CONFIG_INCLUDE_DIR AND NOT OpenCV_CONFIG_INCLUDE_DIR STREQUAL OpenCV_INCLUDE_DIR)
  string(APPEND VPRFILTER_PC_OPENCV_CFLAGS " -isystem ${OpenCV_CONFIG_INCLUDE_DIR}")
endif()
set(VPRFILTER_PC_OPENCV_LIBS "")
foreach(module IN LISTS VPRFILTER_OPENCV_MODULES)
  string(APPEND VPRFILTER_PC_OPENCV_LIBS " -lopencv_${module}")
endforeach()
string(STRIP "${VPRFILTER_PC_OPENCV_LIBS}" VPRFILTER_PC_OPENCV_LIBS)
configure_file(${CMAKE_CURRENT_LIST_DIR}/vprfilter.pc.in ${CMAKE_CURRENT_BINARY_DIR}/vprfilter.pc
               @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/vprfilter.pc
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
