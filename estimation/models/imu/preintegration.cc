#include "estimation/models/imu/preintegration.h"

#include <glog/logging.h>

#include <cmath>

#include "estimation/models/geometry/so3.h"

namespace dualspec {
namespace {

bool AllFinite(const ImuSample& s) { return s.gyro.allFinite() && s.accel.allFinite(); }

bool SameSample(const ImuSample& x, const ImuSample& y) {
  return x.t_ns == y.t_ns && x.gyro == y.gyro && x.accel == y.accel;
}

// Exp(phi) and Jr(phi) with one evaluation of the trigonometric functions (of phi / 2). Same
// formulas and small-angle branch as ExpSO3 / RightJacobianSO3 (so3.h), up to round-off.
void ExpAndRightJacobianSO3(const Eigen::Vector3d& phi, Eigen::Matrix3d* E, Eigen::Matrix3d* Jr) {
  const double theta_sq = phi.squaredNorm();
  if (theta_sq < so3_internal::kSmallAngle * so3_internal::kSmallAngle) {
    *E = ExpSO3(phi);
    *Jr = RightJacobianSO3(phi);
    return;
  }
  const double theta = std::sqrt(theta_sq);
  const double s_half = std::sin(0.5 * theta);
  const double c_half = std::cos(0.5 * theta);
  const double s = s_half / theta;
  *E = Eigen::Quaterniond(c_half, s * phi.x(), s * phi.y(), s * phi.z()).toRotationMatrix();
  // Jr = I - a W + b W^2 with W = [phi]x, W^2 = phi phi^T - theta^2 I,
  // 1 - cos(theta) = 2 sin^2(theta/2) and sin(theta) = 2 sin(theta/2) cos(theta/2).
  const double a = 2.0 * s_half * s_half / theta_sq;
  const double b = (theta - 2.0 * s_half * c_half) / (theta_sq * theta);
  Jr->noalias() = b * phi * phi.transpose();
  Jr->diagonal().array() += 1.0 - b * theta_sq;
  Jr->noalias() -= a * Hat(phi);
}

// The blocks of the step Jacobians (docs/imu.md) that are not 0, I or h I; the others are
// multiples of them (h = dt):
//   A = [ Et       0    0 ]   B = [ G0       0      ]   C = [ G0       0      ]
//       [ D        I    0 ]       [ G1       Ha     ]       [ G1       Hb     ]
//       [ h/2 D    h I  I ]       [ h/2 G1   h/2 Ha ]       [ h/2 G1   h/2 Hb ]
struct StepBlocks {
  Eigen::Matrix3d Et;  // E^T
  Eigen::Matrix3d D;   // h da/dphi
  Eigen::Matrix3d G0;  // h/2 Jr
  Eigen::Matrix3d G1;  // h da/dng
  Eigen::Matrix3d Ha;  // h/2 R
  Eigen::Matrix3d Hb;  // h/2 R'
};

// IntegrateMidpointStep, with the Jacobians as blocks when `blocks` is non-null.
PreintegratedDelta MidpointStep(const PreintegratedDelta& delta, const Eigen::Vector3d& w_a,
                                const Eigen::Vector3d& w_b, const Eigen::Vector3d& f_a,
                                const Eigen::Vector3d& f_b, double dt, StepBlocks* blocks) {
  const double hh = 0.5 * dt;
  const Eigen::Vector3d theta = hh * (w_a + w_b);
  Eigen::Matrix3d E, Jr;
  if (blocks != nullptr) {
    ExpAndRightJacobianSO3(theta, &E, &Jr);
  } else {
    E = ExpSO3(theta);
  }
  const Eigen::Matrix3d& R = delta.delta_R;
  PreintegratedDelta next;
  next.delta_R.noalias() = R * E;
  // Trapezoid on the specific force rotated into I_i: both ends use their own rotation,
  // R f_a + R' f_b = R u with u = f_a + E f_b.
  const Eigen::Vector3d u = f_a + E * f_b;
  const Eigen::Vector3d a_mid = 0.5 * (R * u);
  next.delta_p = delta.delta_p + dt * delta.delta_v + (0.5 * dt * dt) * a_mid;
  next.delta_v = delta.delta_v + dt * a_mid;

  if (blocks != nullptr) {
    // delta_phi' = E^T delta_phi + Jr(theta) dt (n_g,a + n_g,b)/2, and
    // R Exp(delta_phi) f ~= R f - R [f]x delta_phi for the two ends of the trapezoid:
    // da/dphi = -(R [f_a]x + R' [f_b]x E^T) / 2 = -R [u]x / 2, as R E [f]x E^T = R [E f]x.
    blocks->Et = E.transpose();
    blocks->D.noalias() = -hh * (R * Hat(u));
    blocks->G0 = hh * Jr;
    // h da/dng = -(h^2/4) R' [f_b]x Jr: the gyro noise of either end enters through theta / 2.
    const Eigen::Matrix3d Rb_fb = next.delta_R * Hat(f_b);
    blocks->G1.noalias() = (-0.5 * hh * dt) * (Rb_fb * Jr);
    blocks->Ha = hh * R;
    blocks->Hb = hh * next.delta_R;
  }
  return next;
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
  if (jacobians == nullptr) return MidpointStep(delta, w_a, w_b, f_a, f_b, dt, nullptr);
  StepBlocks k;
  const PreintegratedDelta next = MidpointStep(delta, w_a, w_b, f_a, f_b, dt, &k);
  const double hh = 0.5 * dt;

  Eigen::Matrix<double, 9, 9>& A = jacobians->A;
  A.setIdentity();
  A.block<3, 3>(0, 0) = k.Et;
  A.block<3, 3>(3, 0) = k.D;
  A.block<3, 3>(6, 0) = hh * k.D;
  A.block<3, 3>(6, 3) = dt * Eigen::Matrix3d::Identity();

  Eigen::Matrix<double, 9, 6>& B = jacobians->B;
  B.block<3, 3>(0, 0) = k.G0;
  B.block<3, 3>(3, 0) = k.G1;
  B.block<3, 3>(6, 0) = hh * k.G1;
  B.block<3, 3>(0, 3).setZero();
  Eigen::Matrix<double, 9, 6>& C = jacobians->C;
  C.leftCols<3>() = B.leftCols<3>();  // the gyro noise of both ends enters through theta only
  C.block<3, 3>(0, 3).setZero();
  // Accelerometer noise of each end: half of the trapezoid, rotated by that end's rotation.
  B.block<3, 3>(3, 3) = k.Ha;
  B.block<3, 3>(6, 3) = hh * k.Ha;
  C.block<3, 3>(3, 3) = k.Hb;
  C.block<3, 3>(6, 3) = hh * k.Hb;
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
  // IntegrateChecked relies on one variance per sensor.
  CHECK(sample_noise_var_.head<3>().isConstant(sample_noise_var_(0)) &&
        sample_noise_var_.tail<3>().isConstant(sample_noise_var_(3)));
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
  last_half_dt_ = 0.0;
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
  using Eigen::Matrix3d;
  const double dt = 1e-9 * static_cast<double>(b.t_ns - a.t_ns);
  const double hh = 0.5 * dt;
  StepBlocks k;
  const PreintegratedDelta next =
      MidpointStep(delta_, a.gyro - bias_lin_.b_g, b.gyro - bias_lin_.b_g, a.accel - bias_lin_.b_a,
                   b.accel - bias_lin_.b_a, dt, &k);

  // error' = A error + B n_a + C n_b. The noise n_a of sample a already entered the previous
  // interval (as its n_b), so it is correlated with `error`: S = Cov(error, n_a) = C_prev Q.
  // Treating n_a as fresh (no S terms) would give an interior sample (1/2)^2 + (1/2)^2 of its
  // weight instead of (1/2 + 1/2)^2: half the variance.
  //   P' = A P A^T + B Q B^T + C Q C^T + A S B^T + (A S B^T)^T
  // is evaluated on 3x3 blocks (StepBlocks: most blocks of A, B, C are 0, I or multiples of
  // others). Nij is block (i, j) of P', i, j in {phi, v, p}; only i >= j are computed, the blocks
  // above the diagonal are their transposes and the diagonal ones are symmetrised.
  // Q = diag(q_g I, q_a I) (ImuNoiseParams has one density per sensor).
  const double q_g = sample_noise_var_(0);
  const double q_a = sample_noise_var_(3);
  const Matrix9d& P = covariance_;
  const auto P00 = P.block<3, 3>(0, 0);
  const auto P10 = P.block<3, 3>(3, 0);
  const auto P20 = P.block<3, 3>(6, 0);
  const auto P11 = P.block<3, 3>(3, 3);
  const auto P21 = P.block<3, 3>(6, 3);
  const auto P22 = P.block<3, 3>(6, 6);
  // A P (the blocks that the lower half of A P A^T needs), then (A P) A^T.
  const Matrix3d D_P00 = k.D * P00;
  const Matrix3d D_P01 = k.D * P10.transpose();
  const Matrix3d AP10 = D_P00 + P10;
  const Matrix3d AP20 = hh * D_P00 + dt * P10 + P20;
  const Matrix3d AP21 = hh * D_P01 + dt * P11 + P21;
  const Matrix3d AP20_Dt = AP20 * k.D.transpose();
  Matrix3d N00 = (k.Et * P00) * k.Et.transpose();
  Matrix3d N10 = AP10 * k.Et.transpose();
  Matrix3d N20 = AP20 * k.Et.transpose();
  Matrix3d N11 = AP10 * k.D.transpose() + D_P01 + P11;
  Matrix3d N21 = AP20_Dt + AP21;
  Matrix3d N22 = hh * (AP20_Dt + k.D * P20.transpose()) + dt * (AP21 + P21.transpose()) + P22;

  // B Q B^T + C Q C^T: B and C share their gyro column (hence twice its term); the accelerometer
  // terms are (h/2)^2 q_a (R R^T + R' R'^T) = 2 (h/2)^2 q_a I.
  const Matrix3d W10 = (2.0 * q_g) * (k.G1 * k.G0.transpose());
  Matrix3d W11 = (2.0 * q_g) * (k.G1 * k.G1.transpose());
  W11.diagonal().array() += 2.0 * hh * hh * q_a;
  N00.noalias() += (2.0 * q_g) * (k.G0 * k.G0.transpose());
  N10 += W10;
  N20 += hh * W10;
  N11 += W11;
  N21 += hh * W11;
  N22 += (hh * hh) * W11;

  if (a_shares_noise) {
    // S = C_prev Q: its (phi, accel) block is zero, its (v, accel) block is q_a h_prev/2 R (the
    // previous interval ended at R) and its (p, accel) block h_prev/2 times that.
    const Matrix96d& S = cross_last_sample_;
    const auto S0g = S.block<3, 3>(0, 0);
    const auto S1g = S.block<3, 3>(3, 0);
    const auto S2g = S.block<3, 3>(6, 0);
    // A S ...
    const Matrix3d D_S0g = k.D * S0g;
    const Matrix3d AS0g = k.Et * S0g;
    const Matrix3d AS1g = D_S0g + S1g;
    const Matrix3d AS2g = hh * D_S0g + dt * S1g + S2g;
    // ... times B^T, whose third block column is h/2 times the second. The accelerometer parts
    // give (v, accel) (h/2 R)^T = c I and (dt + h_prev/2) c I, with c = q_a h_prev/2 h/2.
    const double c = q_a * last_half_dt_ * hh;
    const Matrix3d T00 = AS0g * k.G0.transpose();
    const Matrix3d T01 = AS0g * k.G1.transpose();
    const Matrix3d T10 = AS1g * k.G0.transpose();
    Matrix3d T11 = AS1g * k.G1.transpose();
    T11.diagonal().array() += c;
    const Matrix3d T20 = AS2g * k.G0.transpose();
    Matrix3d T21 = AS2g * k.G1.transpose();
    T21.diagonal().array() += (dt + last_half_dt_) * c;
    N00 += T00 + T00.transpose();
    N10 += T10 + T01.transpose();
    N20 += T20 + hh * T01.transpose();
    N11 += T11 + T11.transpose();
    N21 += T21 + hh * T11.transpose();
    N22 += hh * (T21 + T21.transpose());
  }
  Matrix9d& P_next = covariance_;
  P_next.block<3, 3>(0, 0) = 0.5 * (N00 + N00.transpose());
  P_next.block<3, 3>(3, 3) = 0.5 * (N11 + N11.transpose());
  P_next.block<3, 3>(6, 6) = 0.5 * (N22 + N22.transpose());
  P_next.block<3, 3>(3, 0) = N10;
  P_next.block<3, 3>(0, 3) = N10.transpose();
  P_next.block<3, 3>(6, 0) = N20;
  P_next.block<3, 3>(0, 6) = N20.transpose();
  P_next.block<3, 3>(6, 3) = N21;
  P_next.block<3, 3>(3, 6) = N21.transpose();

  // S' = C Q.
  Matrix96d& S_next = cross_last_sample_;
  S_next.block<3, 3>(0, 0) = q_g * k.G0;
  S_next.block<3, 3>(3, 0) = q_g * k.G1;
  S_next.block<3, 3>(6, 0) = (hh * q_g) * k.G1;
  S_next.block<3, 3>(0, 3).setZero();
  S_next.block<3, 3>(3, 3) = q_a * k.Hb;
  S_next.block<3, 3>(6, 3) = (hh * q_a) * k.Hb;
  last_half_dt_ = hh;

  // A bias error acts like a noise that is the same (with opposite sign) at both samples:
  // J' = A J - (B + C). The (phi, b_a) block of J stays zero (dR/dba = 0). Blocks are updated
  // from the bottom up so that each reads the ones above it before they change.
  Matrix96d& J = bias_jacobian_;
  const Matrix3d J0g = J.block<3, 3>(0, 0);
  const Matrix3d D_J0g_2G1 = k.D * J0g - 2.0 * k.G1;
  const Matrix3d Ha_Hb = k.Ha + k.Hb;
  J.block<3, 3>(6, 0) += hh * D_J0g_2G1 + dt * J.block<3, 3>(3, 0);
  J.block<3, 3>(3, 0) += D_J0g_2G1;
  J.block<3, 3>(0, 0) = k.Et * J0g - 2.0 * k.G0;
  J.block<3, 3>(6, 3) += dt * J.block<3, 3>(3, 3) - hh * Ha_Hb;
  J.block<3, 3>(3, 3) -= Ha_Hb;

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
