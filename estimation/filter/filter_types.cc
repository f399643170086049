#include "estimation/filter/filter_types.h"

#include "estimation/models/geometry/so3.h"

namespace dualspec::filter {

const char* VoStatusName(VoStatus status) {
  switch (status) {
    case VoStatus::kAccepted:
      return "accepted";
    case VoStatus::kRejectedGate:
      return "rejected_gate";
    case VoStatus::kRejectedLate:
      return "rejected_late";
    case VoStatus::kBeforeInit:
      return "before_init";
    case VoStatus::kUsedForInit:
      return "init";
    case VoStatus::kNoImu:
      return "no_imu";
    case VoStatus::kRejectedInvalid:
      return "rejected_invalid";
  }
  return "unknown";
}

Vector6d VoNoiseVariance(const io::CameraSensorConfig& camera, double range_m) {
  const double sigma_rot = camera.vo_sigma_rotation;
  const double sigma_pos = camera.VoSigmaPosition(range_m);
  Vector6d variance;
  variance << Eigen::Vector3d::Constant(sigma_rot * sigma_rot),
      Eigen::Vector3d::Constant(sigma_pos * sigma_pos);
  return variance;
}

VoLinearization LinearizeVo(const Eigen::Matrix3d& R_T_I, const Eigen::Vector3d& p_T_I,
                            const SE3d& T_I_C, const SE3d& T_T_C_meas) {
  const Eigen::Matrix3d R_I_C = T_I_C.R();
  const Eigen::Vector3d& p_I_C = T_I_C.translation();
  const Eigen::Matrix3d R_T_C = R_T_I * R_I_C;
  const Eigen::Vector3d p_T_C = p_T_I + R_T_I * p_I_C;
  VoLinearization lin;
  lin.T_T_C_pred = SE3d(R_T_C, p_T_C);
  const Eigen::Vector3d r_rot = LogSO3<double>(R_T_C.transpose() * T_T_C_meas.R());
  lin.residual << r_rot, T_T_C_meas.translation() - p_T_C;
  // R_T_C(dx) = R_T_C Exp(R_I_C^T dtheta), so Log(R_T_C(dx)^T R_meas) = Log(Exp(-R_I_C^T dtheta)
  // Exp(r_rot)) ~= r_rot - Jl^-1(r_rot) R_I_C^T dtheta;  p_T_C(dx) ~= p_T_C + dp - R_T_I [p_I_C]x
  // dtheta.
  lin.H.setZero();
  lin.H.block<3, 3>(0, 0) = LeftJacobianInverseSO3<double>(r_rot) * R_I_C.transpose();
  lin.H.block<3, 3>(3, 0) = -R_T_I * Hat<double>(p_I_C);
  lin.H.block<3, 3>(3, 3).setIdentity();
  return lin;
}

VoPoseOfImu ImuPoseFromVo(const io::VoMeasurement& measurement,
                          const io::CameraSensorConfig& camera) {
  const Eigen::Matrix3d R_I_C = camera.T_I_C.R();
  const Eigen::Vector3d& p_I_C = camera.T_I_C.translation();
  VoPoseOfImu out;
  out.R_T_I = measurement.T_T_C.R() * R_I_C.transpose();
  out.p_T_I = measurement.T_T_C.translation() - out.R_T_I * p_I_C;
  // Truth: R_T_C = R_meas Exp(-n_rot), p_T_C = p_meas - n_pos. Hence dtheta = -R_I_C n_rot and
  // dp = -n_pos + R_T_I [p_I_C]x dtheta (the lever arm turns attitude noise into position noise).
  Matrix6d J = Matrix6d::Zero();
  J.block<3, 3>(0, 0) = -R_I_C;
  J.block<3, 3>(3, 0) = out.R_T_I * Hat<double>(p_I_C) * J.block<3, 3>(0, 0);
  J.block<3, 3>(3, 3) = -Eigen::Matrix3d::Identity();
  const Vector6d variance = VoNoiseVariance(camera, measurement.T_T_C.translation().norm());
  out.covariance = J * variance.asDiagonal() * J.transpose();
  out.covariance = 0.5 * (out.covariance + out.covariance.transpose()).eval();
  return out;
}

NavState NavStateFromGroundTruth(const io::GroundTruthState& truth) {
  NavState x;
  x.t_ns = truth.t_ns;
  x.R_T_I = truth.T_T_I.R();
  x.p_T_I = truth.T_T_I.translation();
  x.v_T_I = truth.v_T_I;
  x.bias.b_g = truth.b_g;
  x.bias.b_a = truth.b_a;
  return x;
}

}  // namespace dualspec::filter
