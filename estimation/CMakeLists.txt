# Shared models: geometry, cameras, IMU. Used by calib/ and estimation/ alike.
file(GLOB_RECURSE DUALSPEC_MODELS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/models/*.cc)
dualspec_library(models SOURCES ${DUALSPEC_MODELS_SOURCES} DEPS Eigen3::Eigen glog::glog)

# Validated readers and writers of every file format in docs/formats.md.
file(GLOB_RECURSE DUALSPEC_IO_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/io/*.cc)
dualspec_library(io SOURCES ${DUALSPEC_IO_SOURCES} DEPS dualspec::models yaml-cpp glog::glog)

# Synthetic motion and sensor signals (tests, demo, simulators).
file(GLOB_RECURSE DUALSPEC_SIM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/sim/*.cc)
dualspec_library(sim SOURCES ${DUALSPEC_SIM_SOURCES} DEPS dualspec::models dualspec::io)

# Estimators over the shared models: EKF (filter/), metrics (metrics/), smoothers (smoother/).
file(GLOB_RECURSE DUALSPEC_ESTIMATION_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/filter/*.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/metrics/*.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/smoother/*.cc)
dualspec_library(estimation SOURCES ${DUALSPEC_ESTIMATION_SOURCES}
  DEPS dualspec::models dualspec::io Ceres::ceres)
