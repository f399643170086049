#include "estimation/filter/error_state_ekf.h"

#include <glog/logging.h>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <sstream>

#include "estimation/filter/chi_square.h"
#include "estimation/models/geometry/so3.h"

namespace dualspec::filter {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

int64_t SecondsToNs(double s) { return static_cast<int64_t>(std::llround(s * 1e9)); }

Eigen::Matrix3d Reorthonormalize(const Eigen::Matrix3d& R) {
  return Eigen::Quaterniond(R).normalized().toRotationMatrix();
}

// Phi P Phi^T + Q for Phi = [F G; 0 I] (9 navigation rows, 6 bias rows that stay): half the
// multiplications of the dense product, same result. lazyProduct: coefficient-wise kernels,
// which beat Eigen's blocked GEMM (packing) at these fixed small sizes.
Matrix15d PropagateCovariance(const Matrix15d& Phi, const Matrix15d& Q, const Matrix15d& P) {
  const Eigen::Matrix<double, 9, 9> F = Phi.topLeftCorner<9, 9>();
  const Eigen::Matrix<double, 9, 6> G = Phi.topRightCorner<9, 6>();
  const Eigen::Matrix<double, 9, 9> Pnn = P.topLeftCorner<9, 9>();
  const Eigen::Matrix<double, 9, 6> Pnb = P.topRightCorner<9, 6>();
  const Eigen::Matrix<double, 6, 6> Pbb = P.bottomRightCorner<6, 6>();
  // Rows of Phi P: U for the bias columns, M for the navigation columns.
  const Eigen::Matrix<double, 9, 6> U = F.lazyProduct(Pnb) + G.lazyProduct(Pbb);
  const Eigen::Matrix<double, 9, 9> M = F.lazyProduct(Pnn) + G.lazyProduct(Pnb.transpose());
  Matrix15d out;
  out.topLeftCorner<9, 9>() = M.lazyProduct(F.transpose()) + U.lazyProduct(G.transpose());
  out.topRightCorner<9, 6>() = U;
  out.bottomLeftCorner<6, 9>() = U.transpose();
  out.bottomRightCorner<6, 6>() = Pbb;
  out += Q;
  return 0.5 * (out + out.transpose());
}

}  // namespace

std::string ErrorStateEkfOptions::Validate() const {
  std::ostringstream why;
  if (!(gate_probability > 0.0 && gate_probability < 1.0))
    why << "gate_probability must be in (0, 1) (got " << gate_probability << "); ";
  if (!(std::isfinite(max_covariance_interval_s) && max_covariance_interval_s > 0.0))
    why << "max_covariance_interval_s must be positive (got " << max_covariance_interval_s << "); ";
  if (!(std::isfinite(gap_factor) && gap_factor >= 1.0))
    why << "gap_factor must be >= 1 (got " << gap_factor << "); ";
  std::string s = why.str();
  if (!s.empty()) s.resize(s.size() - 2);
  return s;
}

ErrorStateEkf::ErrorStateEkf(const PreintegrationParams& imu, const Cameras& cameras,
                             const ErrorStateEkfOptions& options)
    : imu_(imu), cameras_(cameras), options_(options), pim_(imu, ImuBias()) {
  const std::string why = options.Validate();
  CHECK(why.empty()) << "invalid ErrorStateEkfOptions: " << why;
  gate_threshold_ = options_.gating ? ChiSquareQuantile(options_.gate_probability, 6.0)
                                    : std::numeric_limits<double>::infinity();
  zero_velocity_gate_threshold_ = options_.gating
                                      ? ChiSquareQuantile(options_.gate_probability, 3.0)
                                      : std::numeric_limits<double>::infinity();
  gap_threshold_ns_ = SecondsToNs(options_.gap_factor * imu_.noise.SamplePeriod());
  max_interval_ns_ = SecondsToNs(options_.max_covariance_interval_s);
}

void ErrorStateEkf::Initialize(const NavState& state, const Matrix15d& P) {
  CHECK(P.allFinite()) << "ErrorStateEkf::Initialize: non-finite prior covariance";
  state_i_ = state;
  state_i_.R_T_I = Reorthonormalize(state.R_T_I);
  current_ = state_i_;
  P_i_ = 0.5 * (P + P.transpose());
  have_last_sample_ = false;
  pim_.Reset(state_i_.bias.b_g, state_i_.bias.b_a);
  initialized_ = true;
}

void ErrorStateEkf::IntervalTransition(const PreintegratedImu& pim, const Eigen::Matrix3d& R_T_I_i,
                                       Matrix15d* Phi, Matrix15d* Q) {
  const double dt = pim.DeltaT();
  const Eigen::Matrix3d& R = R_T_I_i;
  // Truth over the interval (noise-free deltas at the true biases b = b_est + db, preintegration
  // noise eta = [eta_phi, eta_v, eta_p] with measured = true (+) eta):
  //   R_j = R_i Exp(dtheta_i) dR Exp(dR_dbg db_g) Exp(-eta_phi)
  //   v_j = v_i + g dt + R_i Exp(dtheta_i) (dv + dv_db db - eta_v),   p_j likewise.
  // First order in the errors gives the rows below (docs/ekf.md, "Propagation").
  Phi->setIdentity();
  Phi->block<3, 3>(kTheta, kTheta) = pim.DeltaR().transpose();
  Phi->block<3, 3>(kTheta, kBg) = pim.dR_dbg();
  Phi->block<3, 3>(kPos, kTheta) = -R * Hat<double>(pim.DeltaP());
  Phi->block<3, 3>(kPos, kVel) = dt * Eigen::Matrix3d::Identity();
  Phi->block<3, 3>(kPos, kBg) = R * pim.dp_dbg();
  Phi->block<3, 3>(kPos, kBa) = R * pim.dp_dba();
  Phi->block<3, 3>(kVel, kTheta) = -R * Hat<double>(pim.DeltaV());
  Phi->block<3, 3>(kVel, kBg) = R * pim.dv_dbg();
  Phi->block<3, 3>(kVel, kBa) = R * pim.dv_dba();

  // Noise: -[eta_phi; R_i eta_p; R_i eta_v] (the preintegration orders [phi, v, p]).
  const PreintegratedImu::Matrix9d& S = pim.Covariance();
  const Eigen::Matrix3d Spp = S.block<3, 3>(0, 0);
  const Eigen::Matrix3d Svv = S.block<3, 3>(3, 3);
  const Eigen::Matrix3d Spos = S.block<3, 3>(6, 6);
  const Eigen::Matrix3d Sphi_v = S.block<3, 3>(0, 3);
  const Eigen::Matrix3d Sphi_p = S.block<3, 3>(0, 6);
  const Eigen::Matrix3d Sp_v = S.block<3, 3>(6, 3);
  Q->setZero();
  Q->block<3, 3>(kTheta, kTheta) = Spp;
  Q->block<3, 3>(kTheta, kPos) = Sphi_p * R.transpose();
  Q->block<3, 3>(kTheta, kVel) = Sphi_v * R.transpose();
  Q->block<3, 3>(kPos, kPos) = R * Spos * R.transpose();
  Q->block<3, 3>(kPos, kVel) = R * Sp_v * R.transpose();
  Q->block<3, 3>(kVel, kVel) = R * Svv * R.transpose();
  Q->block<3, 3>(kPos, kTheta) = Q->block<3, 3>(kTheta, kPos).transpose();
  Q->block<3, 3>(kVel, kTheta) = Q->block<3, 3>(kTheta, kVel).transpose();
  Q->block<3, 3>(kVel, kPos) = Q->block<3, 3>(kPos, kVel).transpose();
  // Bias random walk over the interval. Its effect inside the interval on the other states is
  // of order sigma_rw^2 dt^3 and is left out; max_covariance_interval_s bounds dt.
  const Eigen::Matrix<double, 6, 6> Qb = pim.Params().noise.BiasRandomWalkCovariance(dt);
  Q->block<6, 6>(kBg, kBg) = Qb;
}

void ErrorStateEkf::RestartPreintegration() {
  pim_.Reset(state_i_.bias.b_g, state_i_.bias.b_a);
  if (have_last_sample_) pim_.Add(last_sample_);  // the anchor: same instant as state_i_
}

void ErrorStateEkf::CloseInterval() {
  if (pim_.Empty()) return;
  Matrix15d Phi, Q;
  IntervalTransition(pim_, state_i_.R_T_I, &Phi, &Q);
  P_i_ = PropagateCovariance(Phi, Q, P_i_);
  state_i_ = current_;
  state_i_.R_T_I = Reorthonormalize(current_.R_T_I);
  current_.R_T_I = state_i_.R_T_I;
  RestartPreintegration();
}

void ErrorStateEkf::BridgeGap(const ImuSample& sample) {
  CloseInterval();
  // A midpoint step whose two end samples carry per-sample white noise of variance 2 Q_c / dt:
  // the attitude then gets dt^2/4 * 2 * (2 Q_c / dt) = Q_c dt, what continuous white noise
  // integrates to over dt, i.e. what the missing samples would have carried. (With the noise of
  // one nominal period T per end sample, Q_c / T, the step would get Q_c dt^2 / (2 T): wrong by
  // the factor dt / 2T, 50x for a 0.5 s gap at 200 Hz.)
  const double dt = 1e-9 * static_cast<double>(sample.t_ns - last_sample_.t_ns);
  PreintegrationParams gap_params = imu_;
  gap_params.noise.update_rate_hz = 2.0 / dt;
  PreintegratedImu gap(gap_params, state_i_.bias);
  gap.Add(last_sample_);
  gap.Add(sample);
  Matrix15d Phi, Q;
  IntervalTransition(gap, state_i_.R_T_I, &Phi, &Q);
  P_i_ = PropagateCovariance(Phi, Q, P_i_);
  const ImuNavState x = gap.Predict(state_i_.R_T_I, state_i_.p_T_I, state_i_.v_T_I);
  current_.t_ns = sample.t_ns;
  current_.R_T_I = Reorthonormalize(x.R_T_I);
  current_.p_T_I = x.p_T_I;
  current_.v_T_I = x.v_T_I;
  state_i_ = current_;
  last_sample_ = sample;
  RestartPreintegration();
  ++gap_count_;
}

bool ErrorStateEkf::Propagate(const ImuSample& sample) {
  if (!initialized_ || !sample.gyro.allFinite() || !sample.accel.allFinite()) return false;
  if (!have_last_sample_) {
    if (sample.t_ns < current_.t_ns) return false;
    // The first sample after Initialize anchors the preintegration at the initial instant; when
    // it is later than that instant its values are held back to it.
    ImuSample anchor = sample;
    anchor.t_ns = current_.t_ns;
    pim_.Add(anchor);
    last_sample_ = anchor;
    have_last_sample_ = true;
    if (sample.t_ns == current_.t_ns) return true;
  }
  if (sample.t_ns <= last_sample_.t_ns) return false;
  if (sample.t_ns - last_sample_.t_ns > gap_threshold_ns_) {
    BridgeGap(sample);
    return true;
  }
  if (sample.t_ns - state_i_.t_ns > max_interval_ns_) CloseInterval();
  if (!pim_.Add(sample)) return false;
  const ImuNavState x = pim_.Predict(state_i_.R_T_I, state_i_.p_T_I, state_i_.v_T_I);
  current_.t_ns = sample.t_ns;
  current_.R_T_I = x.R_T_I;
  current_.p_T_I = x.p_T_I;
  current_.v_T_I = x.v_T_I;
  last_sample_ = sample;
  return true;
}

Matrix15d ErrorStateEkf::CurrentCovariance() const {
  if (pim_.Empty()) return P_i_;
  Matrix15d Phi, Q;
  IntervalTransition(pim_, state_i_.R_T_I, &Phi, &Q);
  return PropagateCovariance(Phi, Q, P_i_);
}

Eigen::VectorXd ErrorStateEkf::Sigmas() const { return CurrentCovariance().diagonal().cwiseSqrt(); }

std::vector<VoUpdateResult> ErrorStateEkf::Update(const std::vector<io::VoMeasurement>& rows) {
  std::vector<VoUpdateResult> results;
  results.reserve(rows.size());
  for (const io::VoMeasurement& row : rows) results.push_back(UpdateOne(row));
  return results;
}

VoUpdateResult ErrorStateEkf::UpdateOne(const io::VoMeasurement& row) {
  VoUpdateResult result;
  result.t_ns = row.t_ns;
  result.stream = row.camera;
  result.nis = kNaN;
  if (!initialized_) {
    result.status = VoStatus::kBeforeInit;
    return result;
  }
  if (row.t_ns < current_.t_ns) {
    result.status = VoStatus::kRejectedLate;
    return result;
  }
  const bool valid_stream =
      row.camera >= 0 && row.camera < io::kDatasetCameras && cameras_[row.camera].has_value();
  if (row.t_ns != current_.t_ns || !valid_stream || !row.T_T_C.translation().allFinite() ||
      !row.T_T_C.rotation().coeffs().allFinite()) {
    result.status = VoStatus::kRejectedInvalid;
    if (valid_stream) ++counts_[row.camera].rejected_invalid;
    return result;
  }
  const io::CameraSensorConfig& camera = *cameras_[row.camera];
  StreamUpdateCounts& counts = counts_[row.camera];

  CloseInterval();
  const VoLinearization lin = LinearizeVo(current_.R_T_I, current_.p_T_I, camera.T_I_C, row.T_T_C);
  // Noise at the predicted range, not the measured one: a gross outlier far from the target
  // must not widen its own gate.
  const Vector6d noise = VoNoiseVariance(camera, lin.T_T_C_pred.translation().norm());

  // H is zero outside the [dtheta, dp] columns, so P H^T needs the first 6 columns of P only.
  const Eigen::Matrix<double, 15, 6> PHt = P_i_.leftCols<6>().lazyProduct(lin.H.transpose());
  Matrix6d S = lin.H.lazyProduct(PHt.topRows<6>());
  S.diagonal() += noise;
  S = 0.5 * (S + S.transpose()).eval();
  const Eigen::LLT<Matrix6d> llt(S);
  if (llt.info() != Eigen::Success) {
    result.status = VoStatus::kRejectedInvalid;
    ++counts.rejected_invalid;
    return result;
  }
  const Vector6d S_inv_r = llt.solve(lin.residual);
  result.nis = lin.residual.dot(S_inv_r);
  if (!std::isfinite(result.nis)) {
    result.status = VoStatus::kRejectedInvalid;
    ++counts.rejected_invalid;
    return result;
  }
  if (result.nis > gate_threshold_) {
    result.status = VoStatus::kRejectedGate;
    ++counts.rejected_gate;
    return result;
  }

  // K = P H^T S^-1; S symmetric, so K^T = S^-1 (P H^T)^T.
  const Eigen::Matrix<double, 15, 6> K = llt.solve(PHt.transpose()).transpose();
  const Vector15d dx = PHt * S_inv_r;  // = K r
  // Joseph form: (I - K H) P (I - K H)^T + K R K^T stays symmetric positive semi-definite with
  // any gain, unlike (I - K H) P, whose round-off can make P indefinite over long runs.
  // A = I - K H differs from I in its first 6 columns only (H is zero elsewhere), so
  // A P = P - (K H) P[0:6, :] and (A P) A^T = A P - (A P)[:, 0:6] (K H)^T: the same products
  // without the multiplications by zero.
  const Eigen::Matrix<double, 15, 6> KH = K.lazyProduct(lin.H);
  const Matrix15d AP = P_i_ - KH.lazyProduct(P_i_.topRows<6>());
  const Eigen::Matrix<double, 15, 6> KR = K * noise.asDiagonal();
  Matrix15d P = AP - AP.leftCols<6>().lazyProduct(KH.transpose()) + KR.lazyProduct(K.transpose());

  Inject(dx, P);
  result.status = VoStatus::kAccepted;
  ++counts.accepted;
  return result;
}

void ErrorStateEkf::Inject(const Vector15d& dx, Matrix15d P) {
  // Inject the error and re-express P about the new nominal attitude: Exp(dtheta_est + e) =
  // Exp(dtheta_est) Exp(Jr(dtheta_est) e), so the attitude rows and columns take Jr.
  const Eigen::Vector3d dtheta = dx.segment<3>(kTheta);
  current_.R_T_I = Reorthonormalize(current_.R_T_I * ExpSO3<double>(dtheta));
  current_.p_T_I += dx.segment<3>(kPos);
  current_.v_T_I += dx.segment<3>(kVel);
  current_.bias.b_g += dx.segment<3>(kBg);
  current_.bias.b_a += dx.segment<3>(kBa);
  const Eigen::Matrix3d Jr = RightJacobianSO3<double>(dtheta);
  P.middleRows<3>(kTheta) = (Jr * P.middleRows<3>(kTheta)).eval();
  P.middleCols<3>(kTheta) = (P.middleCols<3>(kTheta) * Jr.transpose()).eval();
  P_i_ = 0.5 * (P + P.transpose());

  state_i_ = current_;
  RestartPreintegration();
}

void ErrorStateEkf::InflateCovariance(int offset, double sigma) {
  CHECK(offset >= 0 && offset + 3 <= kFullErrorDim && std::isfinite(sigma));
  if (!initialized_) return;
  CloseInterval();
  P_i_.block<3, 3>(offset, offset).diagonal().array() += sigma * sigma;
}

bool ErrorStateEkf::UpdateZeroVelocity(double sigma, double* nis) {
  if (nis != nullptr) *nis = kNaN;
  if (!initialized_ || !(std::isfinite(sigma) && sigma > 0.0)) return false;
  CloseInterval();
  // r = 0 - v_est = dv + n: H selects the velocity block, S = P_vv + sigma^2 I.
  const Eigen::Vector3d r = -current_.v_T_I;
  const Eigen::Matrix<double, 15, 3> PHt = P_i_.middleCols<3>(kVel);
  Eigen::Matrix3d S = PHt.middleRows<3>(kVel);
  S.diagonal().array() += sigma * sigma;
  const Eigen::LLT<Eigen::Matrix3d> llt(S);
  if (llt.info() != Eigen::Success) return false;
  const Eigen::Vector3d S_inv_r = llt.solve(r);
  const double q = r.dot(S_inv_r);
  if (nis != nullptr) *nis = q;
  if (!std::isfinite(q) || q > zero_velocity_gate_threshold_) {
    ++zero_velocity_rejected_;
    return false;
  }
  const Eigen::Matrix<double, 15, 3> K = llt.solve(PHt.transpose()).transpose();
  const Vector15d dx = PHt * S_inv_r;
  // Joseph form with A = I - K H, H = [0 0 I 0 0]: A P = P - K P[v, :], (A P) A^T =
  // A P - (A P)[:, v] K^T.
  const Matrix15d AP = P_i_ - K.lazyProduct(P_i_.middleRows<3>(kVel));
  Matrix15d P = AP - AP.middleCols<3>(kVel).lazyProduct(K.transpose()) +
                (sigma * sigma) * K.lazyProduct(K.transpose());
  Inject(dx, P);
  ++zero_velocity_accepted_;
  return true;
}

}  // namespace dualspec::filter
