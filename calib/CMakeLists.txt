# Calibration problems (board detection, dual-spectrum calibration, hand-eye) over the shared
# models. Each Ceres problem gets its own folder; sources are picked up as they are added.
file(GLOB_RECURSE DUALSPEC_CALIB_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
if(DUALSPEC_CALIB_SOURCES)
  dualspec_library(calib SOURCES ${DUALSPEC_CALIB_SOURCES}
    DEPS dualspec::models dualspec::io Ceres::ceres ${OpenCV_LIBS})
endif()
