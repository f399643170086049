// The thesis' filter (Appendix A), equations corrected, as a reference beside the error-state
// EKF (`dualspec estimate --variant thesis`, docs/ekf.md "Thesis variant"):
//   state q_T_I, p_T_I, v_T_I (10 numbers), 9-dof error [dtheta, dp, dv] (filter_types.h);
//   no bias states, no gating; the IMU as control input with one forward-Euler step per sample
//   using the previous sample (the thesis' u_{k-1}):
//     q_k = normalise(q_{k-1} (x) [1, w_{k-1} dt / 2])
//     p_k = p_{k-1} + dt v_{k-1}
//     v_k = v_{k-1} + dt (R(q_{k-1}) f_{k-1} + g_T)
//   P_k = F P_{k-1} F^T + Q at every sample;
//   VO rows of the same instant stacked into one update (the four cases of Appendix A: none,
//   visible, thermal, both), h = T_T_I * T_I_C, P = (I - K H) P as in the thesis (symmetrised).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "estimation/filter/filter_types.h"
#include "estimation/io/asl_dataset.h"
#include "estimation/models/imu/preintegration.h"

namespace dualspec::filter {

class ThesisEkf : public NavigationFilter {
 public:
  using Cameras = std::array<std::optional<io::CameraSensorConfig>, io::kDatasetCameras>;

  /// Noise figures and gravity_T from `imu` (must be valid; the random walks are unused).
  ThesisEkf(const PreintegrationParams& imu, const Cameras& cameras);

  std::string Name() const override { return "thesis_ekf"; }
  int ErrorDim() const override { return kNavErrorDim; }

  /// Takes the top-left 9x9 of P15; the biases of `state` are ignored (the filter has none).
  void Initialize(const NavState& state, const Matrix15d& P15) override;
  bool Initialized() const override { return initialized_; }
  bool Propagate(const ImuSample& sample) override;
  /// Stacks the valid rows into one 6n-dimensional update. Each result's NIS is that row's
  /// 6-dof NIS against the prior (for the record; there is no gate).
  std::vector<VoUpdateResult> Update(const std::vector<io::VoMeasurement>& rows) override;

  int64_t TimeNs() const override { return state_.t_ns; }
  NavState State() const override;
  Eigen::MatrixXd Covariance() const override { return P_; }
  const Matrix9d& P() const { return P_; }

 private:
  PreintegrationParams imu_;
  Cameras cameras_;
  bool initialized_ = false;
  bool have_last_sample_ = false;
  ImuSample last_sample_;
  NavState state_;  // biases stay zero
  Eigen::Quaterniond q_T_I_ = Eigen::Quaterniond::Identity();
  Matrix9d P_ = Matrix9d::Identity();
};

}  // namespace dualspec::filter
