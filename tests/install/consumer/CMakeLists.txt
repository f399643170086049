# A project outside dualspec that uses it through find_package, as a user's would.
cmake_minimum_required(VERSION 3.16)
project(dualspec_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(dualspec REQUIRED)
add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE dualspec::models dualspec::io)
