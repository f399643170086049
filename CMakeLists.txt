cmake_minimum_required(VERSION 3.16)
project(dualspec VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(DUALSPEC_BUILD_TESTS "Build the GTest suite" ON)
option(DUALSPEC_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)

# Every dependency comes from Debian 12 packages (scripts/install-deps.sh).
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Ceres 2.1 REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs calib3d)
find_package(gflags REQUIRED)
find_package(glog REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(Threads REQUIRED)

add_compile_options(-Wall -Wextra)

include(GNUInstallDirs)
set(DUALSPEC_INCLUDE_INSTALL_DIR ${CMAKE_INSTALL_INCLUDEDIR}/dualspec)

# dualspec_library(NAME <target> SOURCES ... DEPS ...): a library with a dualspec::<name> alias,
# exported under the same name so that find_package(dualspec) users write dualspec::<name>.
function(dualspec_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  set(target dualspec_${name})
  if(ARG_SOURCES)
    add_library(${target} ${ARG_SOURCES})
    set(scope PUBLIC)
    set_target_properties(${target} PROPERTIES POSITION_INDEPENDENT_CODE ON)
  else()  # header-only so far
    add_library(${target} INTERFACE)
    set(scope INTERFACE)
  endif()
  add_library(dualspec::${name} ALIAS ${target})
  set_target_properties(${target} PROPERTIES EXPORT_NAME ${name})
  target_include_directories(${target} ${scope}
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
    $<INSTALL_INTERFACE:${DUALSPEC_INCLUDE_INSTALL_DIR}>)
  target_link_libraries(${target} ${scope} ${ARG_DEPS})
  install(TARGETS ${target} EXPORT dualspecTargets
    ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
    LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
endfunction()

add_subdirectory(estimation)
add_subdirectory(calib)
add_subdirectory(apps)

if(DUALSPEC_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

# Headers keep their source layout: #include "estimation/models/geometry/se3.h".
install(DIRECTORY estimation calib DESTINATION ${DUALSPEC_INCLUDE_INSTALL_DIR}
  FILES_MATCHING PATTERN "*.h")

# Plot/report scripts the commands call; they look in share/dualspec after an install.
file(GLOB DUALSPEC_SCRIPTS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/scripts/*.py)
install(FILES ${DUALSPEC_SCRIPTS} DESTINATION ${CMAKE_INSTALL_DATADIR}/dualspec)

include(CMakePackageConfigHelpers)
set(DUALSPEC_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/dualspec)
install(EXPORT dualspecTargets NAMESPACE dualspec:: DESTINATION ${DUALSPEC_CMAKE_DIR})
configure_package_config_file(cmake/dualspecConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/dualspecConfig.cmake INSTALL_DESTINATION ${DUALSPEC_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/dualspecConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/dualspecConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/dualspecConfigVersion.cmake DESTINATION ${DUALSPEC_CMAKE_DIR})
