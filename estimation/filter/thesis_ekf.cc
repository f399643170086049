#include "estimation/filter/thesis_ekf.h"

#include <glog/logging.h>

#include <Eigen/Cholesky>
#include <cmath>
#include <limits>

#include "estimation/models/geometry/so3.h"

namespace dualspec::filter {

ThesisEkf::ThesisEkf(const PreintegrationParams& imu, const Cameras& cameras)
    : imu_(imu), cameras_(cameras) {
  const std::string why = imu.Validate();
  CHECK(why.empty()) << "invalid IMU parameters: " << why;
}

void ThesisEkf::Initialize(const NavState& state, const Matrix15d& P15) {
  CHECK(P15.allFinite()) << "ThesisEkf::Initialize: non-finite prior covariance";
  state_ = state;
  state_.bias = ImuBias();
  q_T_I_ = Eigen::Quaterniond(state.R_T_I).normalized();
  state_.R_T_I = q_T_I_.toRotationMatrix();
  const Matrix9d P = P15.topLeftCorner<9, 9>();
  P_ = 0.5 * (P + P.transpose());
  have_last_sample_ = false;
  initialized_ = true;
}

NavState ThesisEkf::State() const { return state_; }

bool ThesisEkf::Propagate(const ImuSample& sample) {
  if (!initialized_ || !sample.gyro.allFinite() || !sample.accel.allFinite()) return false;
  if (!have_last_sample_) {
    if (sample.t_ns < state_.t_ns) return false;
    last_sample_ = sample;
    have_last_sample_ = true;
    if (sample.t_ns == state_.t_ns) return true;
    last_sample_.t_ns = state_.t_ns;  // hold the first sample back to the initial instant
  }
  if (sample.t_ns <= state_.t_ns) return false;
  const double dt = 1e-9 * static_cast<double>(sample.t_ns - state_.t_ns);
  const Eigen::Vector3d& w = last_sample_.gyro;   // u_{k-1}
  const Eigen::Vector3d& f = last_sample_.accel;  // specific force, in I
  const Eigen::Matrix3d R = state_.R_T_I;         // R(q_{k-1})

  // Covariance: dtheta_k = Exp(w dt)^T dtheta - dt n_g;  dp_k = dp + dt dv;
  // dv_k = dv - dt R [f]x dtheta - dt R n_a. The white noise integrated over dt has variance
  // sigma_c^2 dt (equal to the per-sample sigma_d^2 dt^2 at the nominal rate).
  Matrix9d F = Matrix9d::Identity();
  F.block<3, 3>(kTheta, kTheta) = ExpSO3<double>(-dt * w);
  F.block<3, 3>(kPos, kVel) = dt * Eigen::Matrix3d::Identity();
  F.block<3, 3>(kVel, kTheta) = -dt * R * Hat<double>(f);
  const double sg = imu_.noise.gyroscope_noise_density;
  const double sa = imu_.noise.accelerometer_noise_density;
  Matrix9d P = F * P_ * F.transpose();
  P.block<3, 3>(kTheta, kTheta).diagonal().array() += sg * sg * dt;
  P.block<3, 3>(kVel, kVel).diagonal().array() += sa * sa * dt;
  P_ = 0.5 * (P + P.transpose());

  // Nominal state, forward Euler with the inputs of the previous sample.
  const Eigen::Vector3d half = 0.5 * dt * w;
  const Eigen::Quaterniond dq(1.0, half.x(), half.y(), half.z());
  q_T_I_ = (q_T_I_ * dq).normalized();
  state_.p_T_I += dt * state_.v_T_I;
  state_.v_T_I += dt * (R * f + imu_.gravity_T);
  state_.R_T_I = q_T_I_.toRotationMatrix();
  state_.t_ns = sample.t_ns;
  last_sample_ = sample;
  return true;
}

std::vector<VoUpdateResult> ThesisEkf::Update(const std::vector<io::VoMeasurement>& rows) {
  std::vector<VoUpdateResult> results(rows.size());
  std::vector<int> used;  // indices of the rows that go into the stacked update
  for (size_t k = 0; k < rows.size(); ++k) {
    const io::VoMeasurement& row = rows[k];
    VoUpdateResult& res = results[k];
    res.t_ns = row.t_ns;
    res.stream = row.camera;
    res.nis = std::numeric_limits<double>::quiet_NaN();
    if (!initialized_) {
      res.status = VoStatus::kBeforeInit;
    } else if (row.t_ns < state_.t_ns) {
      res.status = VoStatus::kRejectedLate;
    } else if (row.t_ns != state_.t_ns || row.camera < 0 || row.camera >= io::kDatasetCameras ||
               !cameras_[row.camera] || !row.T_T_C.translation().allFinite() ||
               !row.T_T_C.rotation().coeffs().allFinite()) {
      res.status = VoStatus::kRejectedInvalid;
    } else {
      used.push_back(static_cast<int>(k));
    }
  }
  if (used.empty()) return results;

  const int m = 6 * static_cast<int>(used.size());
  Eigen::VectorXd r(m);
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(m, 9);
  Eigen::VectorXd noise(m);
  for (size_t j = 0; j < used.size(); ++j) {
    const io::VoMeasurement& row = rows[used[j]];
    const io::CameraSensorConfig& camera = *cameras_[row.camera];
    // Corrected Appendix A prediction: p_T_C = p_T_I + R_T_I p_I_C (the lever arm is in I, so it
    // turns with the IMU attitude, not the camera's); R_T_C = R_T_I R_I_C.
    const VoLinearization lin = LinearizeVo(state_.R_T_I, state_.p_T_I, camera.T_I_C, row.T_T_C);
    r.segment<6>(6 * j) = lin.residual;
    H.block<6, 6>(6 * j, 0) = lin.H;
    noise.segment<6>(6 * j) = VoNoiseVariance(camera, lin.T_T_C_pred.translation().norm());
  }
  Eigen::MatrixXd S = H * P_ * H.transpose();
  S.diagonal() += noise;
  S = 0.5 * (S + S.transpose()).eval();
  const Eigen::LLT<Eigen::MatrixXd> llt(S);
  if (llt.info() != Eigen::Success) {
    for (int k : used) results[k].status = VoStatus::kRejectedInvalid;
    return results;
  }
  for (size_t j = 0; j < used.size(); ++j) {
    const Matrix6d Sj = S.block<6, 6>(6 * j, 6 * j);
    const Vector6d rj = r.segment<6>(6 * j);
    results[used[j]].nis = rj.dot(Sj.llt().solve(rj));
    results[used[j]].status = VoStatus::kAccepted;
  }
  const Eigen::MatrixXd K = llt.solve(H * P_).transpose();  // P H^T S^-1
  const Eigen::Matrix<double, 9, 1> dx = K * r;
  // Joseph form (docs/ekf.md), not the thesis' (I - K H) P: the same in exact arithmetic, but it
  // stays positive semi-definite under round-off over long runs of stacked updates.
  const Matrix9d A = Matrix9d::Identity() - K * H;
  const Matrix9d P = A * P_ * A.transpose() + K * noise.asDiagonal() * K.transpose();
  P_ = 0.5 * (P + P.transpose());

  q_T_I_ = (q_T_I_ * ExpQuaternion<double>(dx.segment<3>(kTheta))).normalized();
  state_.R_T_I = q_T_I_.toRotationMatrix();
  state_.p_T_I += dx.segment<3>(kPos);
  state_.v_T_I += dx.segment<3>(kVel);
  return results;
}

}  // namespace dualspec::filter
