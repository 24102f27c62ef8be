# A downstream project: finds the installed vprfilter package and links vprfilter::vprfilter.
cmake_minimum_required(VERSION 3.20)
project(vprfilter_consumer LANGUAGES CXX)
find_package(vprfilter 0.2 CONFIG REQUIRED)
add_executable(vprfilter_consumer main.cc)
target_link_libraries(vprfilter_consumer PRIVATE vprfilter::vprfilter)
