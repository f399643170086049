include(GoogleTest)
find_package(GTest REQUIRED)

# Each tests/<folder>/<name>_test.cc is its own executable dualspec_<name>_test, so that one
# broken test file does not stop the others from building; ctest labels them by folder.
function(dualspec_test_folder folder)
  cmake_parse_arguments(ARG "" "" "DEPS" ${ARGN})
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*_test.cc)
  foreach(source ${sources})
    get_filename_component(name ${source} NAME_WE)
    set(target dualspec_${name})
    add_executable(${target} ${source})
    target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
    target_compile_definitions(${target} PRIVATE
      DUALSPEC_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
      DUALSPEC_BINARY_DIR="${PROJECT_BINARY_DIR}"
      DUALSPEC_TOOL="$<TARGET_FILE:dualspec>")
    if(folder STREQUAL "apps")  # only these need the tool built first
      add_dependencies(${target} dualspec)
    endif()
    target_link_libraries(${target} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gtest_main)
    gtest_discover_tests(${target} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS ${folder})
  endforeach()
endfunction()

dualspec_test_folder(models DEPS dualspec::models dualspec::sim Ceres::ceres ${OpenCV_LIBS})
dualspec_test_folder(io DEPS dualspec::io dualspec::sim)
dualspec_test_folder(sim DEPS dualspec::sim)
dualspec_test_folder(filter DEPS dualspec::estimation dualspec::sim)
dualspec_test_folder(metrics DEPS dualspec::estimation dualspec::sim)
dualspec_test_folder(smoother DEPS dualspec::estimation dualspec::sim)
if(TARGET dualspec_calib)
  dualspec_test_folder(calib DEPS dualspec::calib dualspec::sim)
endif()
# End-to-end tests of the dualspec tool run the built binary (DUALSPEC_TOOL).
dualspec_test_folder(apps DEPS dualspec::io dualspec::sim)

if(DUALSPEC_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()

# The exported CMake package works for another project (installs into the build tree's scratch).
add_test(NAME install_find_package
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install/check_find_package.sh ${PROJECT_BINARY_DIR}
          ${PROJECT_SOURCE_DIR})
set_tests_properties(install_find_package PROPERTIES LABELS install TIMEOUT 600)

# The hand-eye real-data test detects the AprilTag of ViSP's eye-to-hand set with OpenCV's aruco
# module (Debian's libopencv-contrib) when it is there.
if(TARGET dualspec_handeye_real_data_test AND TARGET opencv_aruco)
  target_link_libraries(dualspec_handeye_real_data_test PRIVATE opencv_aruco)
  target_compile_definitions(dualspec_handeye_real_data_test PRIVATE DUALSPEC_HAVE_ARUCO=1)
endif()
