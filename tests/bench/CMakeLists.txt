find_package(benchmark REQUIRED)
# Each tests/bench/<name>_bench.cc is its own Google Benchmark program (not run by ctest).
file(GLOB bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cc)
foreach(source ${bench_sources})
  get_filename_component(name ${source} NAME_WE)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE dualspec::models dualspec::sim benchmark::benchmark_main)
endforeach()
