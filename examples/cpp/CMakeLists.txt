# An application built against an installed vprfilter:
#   cmake -S examples/cpp -B build-example -DCMAKE_PREFIX_PATH=<install prefix>
#   cmake --build build-example
cmake_minimum_required(VERSION 3.20)
project(vprfilter_example LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(vprfilter CONFIG REQUIRED)
add_executable(calibrate_and_localize calibrate_and_localize.cc)
target_link_libraries(calibrate_and_localize PRIVATE vprfilter::vprfilter)
target_compile_options(calibrate_and_localize PRIVATE -Wall -Wextra)
