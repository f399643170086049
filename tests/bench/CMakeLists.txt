find_package(benchmark REQUIRED)
# Each tests/bench/<name>_bench.cc is its own Google Benchmark program (not run by ctest).
set(bench_deps dualspec::models dualspec::io dualspec::sim dualspec::estimation Ceres::ceres
  ${OpenCV_LIBS})
if(TARGET dualspec_calib)
  list(APPEND bench_deps dualspec::calib)
endif()
file(GLOB bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cc)
foreach(source ${bench_sources})
  get_filename_component(name ${source} NAME_WE)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE ${bench_deps} benchmark::benchmark_main)
endforeach()
