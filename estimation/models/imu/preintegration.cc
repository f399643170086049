#include "estimation/models/imu/preintegration.h"

#include <glog/logging.h>

#include "estimation/models/geometry/so3.h"

namespace dualspec {
namespace {

bool AllFinite(const ImuSample& s) { return s.gyro.allFinite() && s.accel.allFinite(); }

bool SameSample(const ImuSample& x, const ImuSample& y) {
  return x.t_ns == y.t_ns && x.gyro == y.gyro && x.accel == y.accel;
}

}  // namespace

std::string PreintegrationParams::Validate() const {
  std::string why = noise.Validate();
  if (!gravity_T.allFinite()) {
    if (!why.empty()) why += "; ";
    why += "gravity_T must be finite";
  }
  return why;
}

PreintegratedDelta IntegrateMidpointStep(const PreintegratedDelta& delta,
                                         const Eigen::Vector3d& w_a, const Eigen::Vector3d& w_b,
                                         const Eigen::Vector3d& f_a, const Eigen::Vector3d& f_b,
                                         double dt, MidpointStepJacobians* jacobians) {
  const Eigen::Vector3d theta = (0.5 * dt) * (w_a + w_b);
  const Eigen::Matrix3d E = ExpSO3(theta);
  PreintegratedDelta next;
  next.delta_R = delta.delta_R * E;
  // Trapezoid on the specific force rotated into I_i: both ends use their own rotation.
  const Eigen::Vector3d a_mid = 0.5 * (delta.delta_R * f_a + next.delta_R * f_b);
  next.delta_p = delta.delta_p + dt * delta.delta_v + (0.5 * dt * dt) * a_mid;
  next.delta_v = delta.delta_v + dt * a_mid;

  if (jacobians != nullptr) {
    // delta_phi' = E^T delta_phi + Jr(theta) dt (n_g,a + n_g,b)/2, and
    // R Exp(delta_phi) f ~= R f - R [f]x delta_phi for the two ends of the trapezoid.
    const Eigen::Matrix3d Jr = RightJacobianSO3(theta);
    const Eigen::Matrix3d Ra_fa = delta.delta_R * Hat(f_a);
    const Eigen::Matrix3d Rb_fb = next.delta_R * Hat(f_b);
    const Eigen::Matrix3d da_dphi = -0.5 * (Ra_fa + Rb_fb * E.transpose());
    const Eigen::Matrix3d da_dng = (-0.25 * dt) * Rb_fb * Jr;  // per sample's gyro noise
    const Eigen::Matrix3d dphi_dng = (0.5 * dt) * Jr;
    const double h2 = 0.5 * dt * dt;

    Eigen::Matrix<double, 9, 9>& A = jacobians->A;
    A.setIdentity();
    A.block<3, 3>(0, 0) = E.transpose();
    A.block<3, 3>(3, 0) = dt * da_dphi;
    A.block<3, 3>(6, 0) = h2 * da_dphi;
    A.block<3, 3>(6, 3) = dt * Eigen::Matrix3d::Identity();

    Eigen::Matrix<double, 9, 6>& B = jacobians->B;
    B.block<3, 3>(0, 0) = dphi_dng;
    B.block<3, 3>(0, 3).setZero();
    B.block<3, 3>(3, 0) = dt * da_dng;
    B.block<3, 3>(6, 0) = h2 * da_dng;
    Eigen::Matrix<double, 9, 6>& C = jacobians->C;
    C.leftCols<3>() = B.leftCols<3>();  // the gyro noise of both ends enters through theta only
    C.block<3, 3>(0, 3).setZero();
    // Accelerometer noise of each end: half of the trapezoid, rotated by that end's rotation.
    B.block<3, 3>(3, 3) = (0.5 * dt) * delta.delta_R;
    B.block<3, 3>(6, 3) = (0.5 * h2) * delta.delta_R;
    C.block<3, 3>(3, 3) = (0.5 * dt) * next.delta_R;
    C.block<3, 3>(6, 3) = (0.5 * h2) * next.delta_R;
  }
  return next;
}

PreintegratedImu::PreintegratedImu(const PreintegrationParams& params, const Eigen::Vector3d& b_g,
                                   const Eigen::Vector3d& b_a)
    : params_(params) {
  const std::string why = params.Validate();
  CHECK(why.empty()) << "invalid preintegration parameters: " << why;
  // One sample carries white noise of the sensor's nominal sample period (docs/imu.md), however
  // long the interval around it happens to be.
  sample_noise_var_ =
      params_.noise.DiscreteNoiseCovariance(params_.noise.SamplePeriod()).diagonal();
  Reset(b_g, b_a);
}

PreintegratedImu::PreintegratedImu(const PreintegrationParams& params, const ImuBias& bias)
    : PreintegratedImu(params, bias.b_g, bias.b_a) {}

void PreintegratedImu::Reset(const Eigen::Vector3d& b_g, const Eigen::Vector3d& b_a) {
  bias_lin_.b_g = b_g;
  bias_lin_.b_a = b_a;
  delta_ = PreintegratedDelta();
  covariance_.setZero();
  bias_jacobian_.setZero();
  cross_last_sample_.setZero();
  start_t_ns_ = end_t_ns_ = 0;
  num_intervals_ = 0;
  have_last_sample_ = false;
  last_sample_ = ImuSample();
}

bool PreintegratedImu::Integrate(const ImuSample& a, const ImuSample& b) {
  if (b.t_ns <= a.t_ns || !AllFinite(a) || !AllFinite(b)) return false;
  if (have_last_sample_ && a.t_ns != end_t_ns_) return false;  // a gap or an overlap
  if (!have_last_sample_) start_t_ns_ = end_t_ns_ = a.t_ns;
  IntegrateChecked(a, b, have_last_sample_ && SameSample(a, last_sample_));
  return true;
}

bool PreintegratedImu::Add(const ImuSample& sample) {
  if (!AllFinite(sample)) return false;
  if (!have_last_sample_) {
    start_t_ns_ = end_t_ns_ = sample.t_ns;
    last_sample_ = sample;
    have_last_sample_ = true;
    return true;
  }
  if (sample.t_ns <= last_sample_.t_ns) return false;
  IntegrateChecked(last_sample_, sample, /*a_shares_noise=*/true);
  return true;
}

void PreintegratedImu::IntegrateChecked(const ImuSample& a, const ImuSample& b,
                                        bool a_shares_noise) {
  const double dt = 1e-9 * static_cast<double>(b.t_ns - a.t_ns);
  MidpointStepJacobians J;
  const PreintegratedDelta next =
      IntegrateMidpointStep(delta_, a.gyro - bias_lin_.b_g, b.gyro - bias_lin_.b_g,
                            a.accel - bias_lin_.b_a, b.accel - bias_lin_.b_a, dt, &J);

  // error' = A error + B n_a + C n_b. The noise n_a of sample a already entered the previous
  // interval (as its n_b), so it is correlated with `error`: S = Cov(error, n_a) = C_prev Q.
  // Treating n_a as fresh (no S terms) would give an interior sample (1/2)^2 + (1/2)^2 of its
  // weight instead of (1/2 + 1/2)^2: half the variance.
  const auto Q = sample_noise_var_.asDiagonal();
  const Matrix96d BQ = J.B * Q;
  const Matrix96d CQ = J.C * Q;
  Matrix9d P = J.A * covariance_ * J.A.transpose() + BQ * J.B.transpose() + CQ * J.C.transpose();
  if (a_shares_noise) {
    const Matrix9d AS_Bt = J.A * cross_last_sample_ * J.B.transpose();
    P += AS_Bt + AS_Bt.transpose();
  }
  covariance_ = 0.5 * (P + P.transpose());
  cross_last_sample_ = CQ;

  // A bias error acts like a noise that is the same (with opposite sign) at both samples.
  bias_jacobian_ = J.A * bias_jacobian_ - (J.B + J.C);

  delta_ = next;
  end_t_ns_ = b.t_ns;
  ++num_intervals_;
  last_sample_ = b;
  have_last_sample_ = true;
}

PreintegratedDelta PreintegratedImu::Corrected(const Eigen::Vector3d& b_g,
                                               const Eigen::Vector3d& b_a) const {
  const Eigen::Vector3d dbg = b_g - bias_lin_.b_g;
  const Eigen::Vector3d dba = b_a - bias_lin_.b_a;
  PreintegratedDelta c;
  c.delta_R = delta_.delta_R * ExpSO3<double>(dR_dbg() * dbg);
  c.delta_v = delta_.delta_v + dv_dbg() * dbg + dv_dba() * dba;
  c.delta_p = delta_.delta_p + dp_dbg() * dbg + dp_dba() * dba;
  return c;
}

ImuNavState PreintegratedImu::PredictWith(const PreintegratedDelta& d,
                                          const ImuNavState& state_i) const {
  const double dt = DeltaT();
  const Eigen::Vector3d& g = params_.gravity_T;
  ImuNavState j;
  j.R_T_I = state_i.R_T_I * d.delta_R;
  j.v_T_I = state_i.v_T_I + dt * g + state_i.R_T_I * d.delta_v;
  j.p_T_I = state_i.p_T_I + dt * state_i.v_T_I + (0.5 * dt * dt) * g + state_i.R_T_I * d.delta_p;
  return j;
}

ImuNavState PreintegratedImu::Predict(const Eigen::Matrix3d& R_T_I_i,
                                      const Eigen::Vector3d& p_T_I_i,
                                      const Eigen::Vector3d& v_T_I_i) const {
  ImuNavState i;
  i.R_T_I = R_T_I_i;
  i.p_T_I = p_T_I_i;
  i.v_T_I = v_T_I_i;
  return PredictWith(delta_, i);
}

ImuNavState PreintegratedImu::Predict(const ImuNavState& state_i, const ImuBias& bias) const {
  return PredictWith(Corrected(bias), state_i);
}

}  // namespace dualspec
