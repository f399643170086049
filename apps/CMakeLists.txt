# The one executable: `dualspec <command> [flags]`. Each command is a small file here that parses
# its flags, calls the libraries and reports; logic lives in the libraries.
file(GLOB DUALSPEC_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_executable(dualspec ${DUALSPEC_APP_SOURCES})
target_include_directories(dualspec PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(dualspec PRIVATE dualspec::models dualspec::io dualspec::sim
  dualspec::estimation gflags glog::glog)
if(TARGET dualspec_calib)
  target_link_libraries(dualspec PRIVATE dualspec::calib)
endif()
install(TARGETS dualspec RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
