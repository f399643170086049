// The error-state EKF: propagation accuracy and order, transition and update Jacobians against
// finite differences, covariance consistency (NEES over seeds), chi-square gating, Joseph-form
// PSD over long runs, a 60 s VO outage, IMU gaps and out-of-order VO rows.
#include "estimation/filter/error_state_ekf.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "estimation/filter/chi_square.h"
#include "estimation/filter/ekf_runner.h"
#include "estimation/io/numbers.h"
#include "estimation/metrics/trajectory_metrics.h"
#include "estimation/models/geometry/so3.h"
#include "filter/ekf_test_util.h"

namespace dualspec::filter {
namespace {

using testing::kSecond;
using testing::MakeSyntheticData;
using testing::SyntheticConfig;
using testing::TestSensors;
using testing::TruthState;

Vector15d ErrorOf(const NavState& est, const io::GroundTruthState& g) {
  return metrics::StateError(est, g, kFullErrorDim);
}

// x (+) dx with the filter's perturbations.
NavState Retract(const NavState& x, const Vector15d& dx) {
  NavState y = x;
  y.R_T_I = x.R_T_I * ExpSO3<double>(dx.segment<3>(kTheta));
  y.p_T_I += dx.segment<3>(kPos);
  y.v_T_I += dx.segment<3>(kVel);
  y.bias.b_g += dx.segment<3>(kBg);
  y.bias.b_a += dx.segment<3>(kBa);
  return y;
}

Vector15d Local(const NavState& x, const NavState& y) {  // y (-) x
  Vector15d d;
  d << LogSO3<double>(x.R_T_I.transpose() * y.R_T_I), y.p_T_I - x.p_T_I, y.v_T_I - x.v_T_I,
      y.bias.b_g - x.bias.b_g, y.bias.b_a - x.bias.b_a;
  return d;
}

EkfRunOptions GtInitOptions() {
  EkfRunOptions o;
  o.init = InitMode::kGroundTruth;
  return o;
}

// ----------------------------------------------------------------------------------------------
// Propagation

// Largest position and attitude error of pure propagation from the exact initial state over
// `seconds` with exact IMU samples at `rate_hz`.
std::pair<double, double> PropagationError(double rate_hz, double seconds) {
  io::SensorsConfig sensors = TestSensors();
  sensors.imu.update_rate_hz = rate_hz;
  SyntheticConfig c;
  c.duration_s = seconds;
  c.imu_noise = false;
  c.vo_enabled = {false, false};
  const io::AslDataset ds = MakeSyntheticData(c, sensors).dataset;
  ErrorStateEkf ekf(sensors.Preintegration(), sensors.cams);
  ekf.Initialize(TruthState(ds.ground_truth->front()), Matrix15d::Identity() * 1e-6);
  double max_p = 0.0, max_r = 0.0;
  for (size_t k = 0; k < ds.imu.size(); ++k) {
    EXPECT_TRUE(ekf.Propagate(ds.imu[k]));
    const Vector15d e = ErrorOf(ekf.State(), (*ds.ground_truth)[k]);
    max_r = std::max(max_r, e.segment<3>(kTheta).norm());
    max_p = std::max(max_p, e.segment<3>(kPos).norm());
  }
  return {max_p, max_r};
}

TEST(ErrorStateEkfPropagation, ExactImuTracksTruthWithSecondOrderError) {
  // Midpoint integration: global error O(dt^2), so halving dt divides it by 4. The tolerance on
  // the ratio (3 to 5) leaves room for the next-order term; Euler (first order) would give 2.
  const auto e100 = PropagationError(100.0, 10.0);
  const auto e200 = PropagationError(200.0, 10.0);
  const auto e400 = PropagationError(400.0, 10.0);
  RecordProperty("position_error_200Hz_m", std::to_string(e200.first));
  EXPECT_GT(e100.first / e200.first, 3.0);
  EXPECT_LT(e100.first / e200.first, 5.0);
  EXPECT_GT(e200.first / e400.first, 3.0);
  EXPECT_LT(e200.first / e400.first, 5.0);
  EXPECT_GT(e100.second / e200.second, 3.0);
  EXPECT_LT(e100.second / e200.second, 5.0);
  // Absolute size at 200 Hz on this motion: the O(dt^2) term (jerk ~0.1 m/s^3, angular
  // acceleration ~0.1 rad/s^2) integrates to well under a millimetre in 10 s.
  EXPECT_LT(e200.first, 1e-3);
  EXPECT_LT(e200.second, 1e-4);
}

TEST(ErrorStateEkfPropagation, TransitionMatchesPerturbedPropagation) {
  // Phi maps an error at the start of an interval (state and biases) to the error at its end:
  // propagate a perturbed truth (re-integrating at the perturbed biases) and difference.
  io::SensorsConfig sensors = TestSensors();
  SyntheticConfig c;
  c.duration_s = 1.0;
  c.imu_noise = false;
  c.vo_enabled = {false, false};
  const io::AslDataset ds = MakeSyntheticData(c, sensors).dataset;
  const PreintegrationParams params = sensors.Preintegration();
  NavState x0 = TruthState(ds.ground_truth->front());
  x0.bias.b_g = Eigen::Vector3d(0.01, -0.02, 0.005);
  x0.bias.b_a = Eigen::Vector3d(0.05, 0.02, -0.04);
  const auto propagate = [&](const NavState& start) {
    PreintegratedImu pim(params, start.bias);
    for (const ImuSample& s : ds.imu) pim.Add(s);
    const ImuNavState j = pim.Predict(start.R_T_I, start.p_T_I, start.v_T_I);
    NavState x = start;
    x.R_T_I = j.R_T_I;
    x.p_T_I = j.p_T_I;
    x.v_T_I = j.v_T_I;
    return std::make_pair(x, pim);
  };
  const auto [xj, pim] = propagate(x0);
  Matrix15d Phi, Q;
  ErrorStateEkf::IntervalTransition(pim, x0.R_T_I, &Phi, &Q);
  Matrix15d Phi_fd;
  const double eps = 1e-6;
  for (int k = 0; k < 15; ++k) {
    Vector15d d = Vector15d::Zero();
    d[k] = eps;
    const NavState plus = propagate(Retract(x0, d)).first;
    const NavState minus = propagate(Retract(x0, -d)).first;
    Phi_fd.col(k) = (Local(xj, plus) - Local(xj, minus)) / (2 * eps);
  }
  // First-order bias Jacobians of the preintegration: exact to O(eps) here.
  EXPECT_LT((Phi - Phi_fd).cwiseAbs().maxCoeff(), 1e-5) << "Phi\n" << Phi << "\nfd\n" << Phi_fd;
  // Q is symmetric PSD and carries the bias random walk.
  EXPECT_LT((Q - Q.transpose()).norm(), 1e-18);
  EXPECT_NEAR(Q(kBg, kBg), std::pow(sensors.imu.gyroscope_random_walk, 2) * 1.0, 1e-15);
  EXPECT_GE(Eigen::SelfAdjointEigenSolver<Matrix15d>(Q).eigenvalues().minCoeff(), -1e-20);
}

// ----------------------------------------------------------------------------------------------
// Update Jacobian

TEST(ErrorStateEkfUpdate, JacobianMatchesFiniteDifferences) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n(0.0, 1.0);
  const auto rand3 = [&](double s) { return Eigen::Vector3d(s * n(rng), s * n(rng), s * n(rng)); };
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Matrix3d R_T_I = ExpSO3<double>(rand3(1.0));
    const Eigen::Vector3d p_T_I = rand3(2.0);
    const SE3d T_I_C(ExpQuaternion<double>(rand3(1.0)), rand3(0.3));
    // A measurement away from the prediction, so the residual is not small.
    const SE3d T_T_C_meas =
        SE3d(R_T_I, p_T_I) * T_I_C * SE3d(ExpQuaternion<double>(rand3(0.1)), rand3(0.1));
    const VoLinearization lin = LinearizeVo(R_T_I, p_T_I, T_I_C, T_T_C_meas);
    const auto residual = [&](const Vector6d& d) {
      const Eigen::Matrix3d R = R_T_I * ExpSO3<double>(d.head<3>());
      const Eigen::Vector3d p = p_T_I + d.tail<3>();
      const SE3d T_T_C = SE3d(R, p) * T_I_C;
      Vector6d r;
      r << LogSO3<double>(T_T_C.R().transpose() * T_T_C_meas.R()),
          T_T_C_meas.translation() - T_T_C.translation();
      return r;
    };
    EXPECT_LT((residual(Vector6d::Zero()) - lin.residual).norm(), 1e-12);
    Matrix6d H_fd;
    const double eps = 1e-6;
    for (int k = 0; k < 6; ++k) {
      Vector6d d = Vector6d::Zero();
      d[k] = eps;
      H_fd.col(k) = -(residual(d) - residual(-d)) / (2 * eps);
    }
    EXPECT_LT((lin.H - H_fd).cwiseAbs().maxCoeff(), 1e-7) << "H\n" << lin.H << "\nfd\n" << H_fd;
  }
}

TEST(ErrorStateEkfUpdate, PerfectMeasurementOfTruthLeavesStateAndShrinksCovariance) {
  const io::SensorsConfig sensors = TestSensors();
  ErrorStateEkf ekf(sensors.Preintegration(), sensors.cams);
  NavState x;
  x.t_ns = 5 * kSecond;
  x.R_T_I = ExpSO3<double>(Eigen::Vector3d(0.3, -1.2, 0.7));
  x.p_T_I = Eigen::Vector3d(1.0, -2.0, 0.5);
  ekf.Initialize(x, Matrix15d::Identity() * 0.01);
  io::VoMeasurement row;
  row.t_ns = x.t_ns;
  row.camera = 1;
  row.T_T_C = x.T_T_I() * sensors.cams[1]->T_I_C;
  const VoUpdateResult r = ekf.UpdateOne(row);
  EXPECT_EQ(r.status, VoStatus::kAccepted);
  EXPECT_NEAR(r.nis, 0.0, 1e-20);
  EXPECT_LT(Local(x, ekf.State()).norm(), 1e-12);
  const Matrix15d P = ekf.CurrentCovariance();
  EXPECT_LT(P(kPos, kPos), 0.01);
  EXPECT_LT(P(kTheta, kTheta), 0.01);
}

// ----------------------------------------------------------------------------------------------
// Consistency: NEES over seeds

struct NeesSums {
  double full = 0, pos = 0, att = 0;
};

// Per seed: the NEES averaged over the check instants; VO init, VO at 1 Hz on both streams.
std::vector<NeesSums> RunSeeds(int seeds, double duration_s, const std::vector<double>& check_s) {
  std::vector<NeesSums> out;
  const EkfRunOptions options;  // defaults: --init vo, gate 0.999
  for (int seed = 1; seed <= seeds; ++seed) {
    SyntheticConfig c;
    c.duration_s = duration_s;
    c.seed = 1000 + seed;
    std::mt19937_64 rng(c.seed * 7919);
    // The true initial bias is a draw from the filter's prior.
    c.initial_bias =
        testing::DrawBias(options.prior.gyro_bias_sigma, options.prior.accel_bias_sigma, &rng);
    const io::AslDataset ds = MakeSyntheticData(c).dataset;
    EkfRunOptions o = options;
    o.covariance_record_interval_s = 0.0;
    const EkfRunResult run = RunEkf(ds, o);
    const metrics::GroundTruthInterpolator gt(*ds.ground_truth);
    NeesSums s;
    for (double t : check_s) {
      const int64_t t_ns = c.t0_ns + static_cast<int64_t>(t * 1e9);
      const auto it =
          std::find_if(run.covariances.begin(), run.covariances.end(),
                       [&](const metrics::NeesSample& r) { return r.state.t_ns >= t_ns; });
      EXPECT_NE(it, run.covariances.end());
      const Eigen::VectorXd e = metrics::StateError(it->state, gt.At(it->state.t_ns), 15);
      const Eigen::MatrixXd& P = it->covariance;
      s.full += metrics::Nees(e, P) / check_s.size();
      s.pos += metrics::Nees(e.segment<3>(kPos), P.block<3, 3>(kPos, kPos)) / check_s.size();
      s.att += metrics::Nees(e.segment<3>(kTheta), P.block<3, 3>(kTheta, kTheta)) / check_s.size();
    }
    out.push_back(s);
  }
  return out;
}

TEST(ErrorStateEkfConsistency, NeesOverSeedsWithinChiSquareBand) {
  // 30 independent runs of 60 s, VO at 1 Hz on both streams (offset by 0.5 s), biases drawn from
  // the prior and random-walking, --init vo. Each run's NEES is averaged over 20, 25, ..., 60 s
  // (after the initial transient); the mean over runs must fall within the two-sided 95% band of
  // the mean of 30 independent chi-square values (15, 3 and 3 dof). Averaging correlated values
  // of one run does not widen their spread, so the band stays valid (and a little generous).
  constexpr int kSeeds = 30;
  std::vector<double> checks;
  for (double t = 20.0; t <= 60.0; t += 5.0) checks.push_back(t - 0.1);
  const std::vector<NeesSums> runs = RunSeeds(kSeeds, 60.0, checks);
  ASSERT_EQ(runs.size(), static_cast<size_t>(kSeeds));
  double full = 0, pos = 0, att = 0;
  for (const NeesSums& r : runs) {
    full += r.full / kSeeds;
    pos += r.pos / kSeeds;
    att += r.att / kSeeds;
  }
  const auto band15 = metrics::MeanChiSquareBand(15, kSeeds);
  const auto band3 = metrics::MeanChiSquareBand(3, kSeeds);
  std::printf("mean NEES full %.3f [%.2f, %.2f], position %.3f, attitude %.3f [%.2f, %.2f]\n", full,
              band15.first, band15.second, pos, att, band3.first, band3.second);
  EXPECT_GT(full, band15.first);
  EXPECT_LT(full, band15.second);
  EXPECT_GT(pos, band3.first);
  EXPECT_LT(pos, band3.second);
  EXPECT_GT(att, band3.first);
  EXPECT_LT(att, band3.second);
}

// ----------------------------------------------------------------------------------------------
// Gating

TEST(ErrorStateEkfGating, RejectsGrossOutliersAndAcceptsNormalRowsAtTheGateRate) {
  // With a 95% gate a consistent filter rejects ~5% of normal rows. Every 7th row is a gross
  // outlier (0.3 m or 0.2 rad, as the simulator's false detections): all of them must go.
  EkfRunOptions options = GtInitOptions();
  options.ekf.gate_probability = 0.95;
  int normal = 0, normal_rejected = 0, outliers = 0, outliers_accepted = 0;
  for (int seed = 1; seed <= 8; ++seed) {
    SyntheticConfig c;
    c.duration_s = 120.0;
    c.vo_rate_hz = 2.0;
    c.vo_offset_s = {0.1, 0.35};
    c.seed = 500 + seed;
    io::AslDataset ds = MakeSyntheticData(c).dataset;
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> n(0.0, 1.0);
    std::set<int64_t> outlier_times;
    for (int cam = 0; cam < 2; ++cam) {
      for (size_t k = 3 + cam; k < ds.vo[cam].size(); k += 7) {
        io::VoMeasurement& row = ds.vo[cam][k];
        Eigen::Vector3d axis(n(rng), n(rng), n(rng));
        axis.normalize();
        if (k % 2 == 0) {
          row.T_T_C.translation() += 0.3 * axis;
        } else {
          row.T_T_C = SE3d(row.T_T_C.rotation() * ExpQuaternion<double>(0.2 * axis),
                           row.T_T_C.translation());
        }
        outlier_times.insert(row.t_ns * 2 + cam);
      }
    }
    const EkfRunResult run = RunEkf(ds, options);
    for (const VoUpdateResult& u : run.updates) {
      const bool is_outlier = outlier_times.count(u.t_ns * 2 + u.stream) > 0;
      if (is_outlier) {
        ++outliers;
        if (u.status == VoStatus::kAccepted) ++outliers_accepted;
      } else {
        ++normal;
        if (u.status == VoStatus::kRejectedGate) ++normal_rejected;
      }
    }
    EXPECT_EQ(run.counts.initialisations, 1);
  }
  EXPECT_GT(outliers, 200);
  EXPECT_EQ(outliers_accepted, 0);
  // Binomial(normal, 0.05): a 4-sigma interval around the mean.
  const double rate = static_cast<double>(normal_rejected) / normal;
  const double sd = std::sqrt(0.05 * 0.95 / normal);
  std::printf("normal rows %d, rejected %d (%.2f%%, expected 5%% +- %.2f%%); outliers %d\n", normal,
              normal_rejected, 100 * rate, 100 * sd, outliers);
  EXPECT_NEAR(rate, 0.05, 4 * sd);
}

TEST(ErrorStateEkfGating, FirstRowAnOutlierIsRecoveredByReinitialisation) {
  SyntheticConfig c;
  c.duration_s = 30.0;
  c.t0_ns = 1700000000'819'037'718;  // rows at odd nanoseconds, as a real log's are
  io::AslDataset ds = MakeSyntheticData(c).dataset;
  ds.vo[0][0].T_T_C.translation() += Eigen::Vector3d(1.0, -0.5, 0.3);  // the init row
  const EkfRunResult run = RunEkf(ds, EkfRunOptions());
  EXPECT_EQ(run.counts.initialisations, 2);
  // The warning gives the row's time exactly as in its CSV (seconds.nanoseconds of the int64
  // ns; through a double, 1.7e9 s would be off by up to ~0.1 us), so it can be grepped for.
  const auto reinit = std::find_if(run.warnings.begin(), run.warnings.end(), [](const auto& w) {
    return w.find("re-initialised from vo") != std::string::npos;
  });
  ASSERT_NE(reinit, run.warnings.end());
  const size_t at = reinit->rfind(" at ") + 4;
  const std::string printed = reinit->substr(at, reinit->rfind(" s") - at);
  int64_t printed_ns = 0;
  ASSERT_EQ(io::ParseSecondsToNanoseconds(printed, &printed_ns), io::ParseStatus::kOk) << *reinit;
  bool is_a_row = false;
  for (const auto& stream : ds.vo)
    for (const io::VoMeasurement& row : stream) is_a_row = is_a_row || row.t_ns == printed_ns;
  EXPECT_TRUE(is_a_row) << *reinit << ": " << printed_ns << " ns is no VO row's time";
  EXPECT_EQ(printed.size() - printed.find('.'), 10u) << printed;  // 9 decimals
  const metrics::GroundTruthInterpolator gt(*ds.ground_truth);
  const Vector15d e = ErrorOf(run.states.back().state, gt.At(run.states.back().state.t_ns));
  EXPECT_LT(e.segment<3>(kPos).norm(), 0.05);
}

TEST(ErrorStateEkfGating, PoorFitIsSaid) {
  EkfRunCounts counts;
  counts.initialisations = 1;
  counts.streams[0].accepted = 4;
  counts.streams[0].used_for_init = 1;
  counts.streams[1].rejected_gate = 5;
  EXPECT_EQ(PoorFitWarning(counts), "");  // half, not more than half
  counts.streams[1].rejected_gate = 6;
  EXPECT_NE(PoorFitWarning(counts).find("6 of 11 rows rejected by the gate, 1 initialisations"),
            std::string::npos);
  counts.streams[1].rejected_gate = 0;
  counts.initialisations = 4;
  EXPECT_NE(PoorFitWarning(counts), "");
  // One stream rejected almost whole beside one that fits (a swapped quaternion in vo1, say):
  // the run as a whole passes, the stream is named.
  counts.initialisations = 1;
  counts.streams[0].accepted = 90;
  counts.streams[1].accepted = 4;
  counts.streams[1].rejected_gate = 5;
  EXPECT_EQ(PoorFitWarning(counts), "");  // 5 of 9: fewer than 10 rows
  counts.streams[1].rejected_gate = 6;
  EXPECT_NE(PoorFitWarning(counts).find("vo1 does not fit this run (6 of 10 rows rejected by the "
                                        "gate; vo0 0 of 91)"),
            std::string::npos)
      << PoorFitWarning(counts);
}

TEST(ErrorStateEkfGating, ReinitialisationSkipsAnOutlierEndingTheRejections) {
  // The init row is off by a metre, so the good rows after it are rejected; the fifth of them,
  // where the re-initialisation would come, is a gross outlier (0.3 rad, 0.5 m). Its attitude
  // does not agree with the rejected row before it through the gyro, so the filter waits one row
  // and starts from a good one: two initialisations, not three.
  SyntheticConfig c;
  c.duration_s = 30.0;
  io::AslDataset ds = MakeSyntheticData(c).dataset;
  ds.vo[0][0].T_T_C.translation() += Eigen::Vector3d(1.0, -0.5, 0.3);
  // Rows in time order after vo0[0] (t = 0): vo1 at 0.5 s (accepted: the filter's position is
  // still uncertain), then rejected vo0 1 s, vo1 1.5 s, vo0 2 s, vo1 2.5 s and vo0 3 s.
  io::VoMeasurement& fifth = ds.vo[0][3];
  fifth.T_T_C =
      SE3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 1, 0).normalized())),
           Eigen::Vector3d(0.5, 0.0, 0.0)) *
      fifth.T_T_C;
  const EkfRunResult run = RunEkf(ds, EkfRunOptions());
  EXPECT_EQ(run.counts.initialisations, 2);
  for (const VoUpdateResult& u : run.updates) {
    if (u.t_ns == fifth.t_ns) {
      EXPECT_NE(u.status, VoStatus::kUsedForInit);
    }
  }
  const metrics::GroundTruthInterpolator gt(*ds.ground_truth);
  const Vector15d e = ErrorOf(run.states.back().state, gt.At(run.states.back().state.t_ns));
  EXPECT_LT(e.segment<3>(kPos).norm(), 0.05);
}

// ----------------------------------------------------------------------------------------------
// Joseph form

void ExpectSymmetricPsd(const Matrix15d& P, const char* what, int64_t t) {
  ASSERT_TRUE(P.allFinite()) << what << " at " << t;
  EXPECT_EQ((P - P.transpose()).cwiseAbs().maxCoeff(), 0.0) << what << " at " << t;
  // Scale each row/column by its sigma: eigenvalues of the correlation matrix are scale-free.
  const Vector15d s = P.diagonal().cwiseSqrt().cwiseInverse();
  const Matrix15d C = s.asDiagonal() * P * s.asDiagonal();
  EXPECT_GT(Eigen::SelfAdjointEigenSolver<Matrix15d>(C).eigenvalues().minCoeff(), 0.0)
      << what << " at " << t;
}

void RunDirect(const io::AslDataset& ds, ErrorStateEkf* ekf, const char* what) {
  std::vector<io::VoMeasurement> rows;
  for (const auto& s : ds.vo) rows.insert(rows.end(), s.begin(), s.end());
  std::sort(rows.begin(), rows.end(),
            [](const io::VoMeasurement& a, const io::VoMeasurement& b) { return a.t_ns < b.t_ns; });
  size_t next = 0;
  for (const ImuSample& s : ds.imu) {
    ASSERT_TRUE(ekf->Propagate(s));
    while (next < rows.size() && rows[next].t_ns == s.t_ns) {
      ekf->UpdateOne(rows[next++]);
      ExpectSymmetricPsd(ekf->CurrentCovariance(), what, s.t_ns);
    }
  }
}

TEST(ErrorStateEkfJoseph, CovarianceStaysSymmetricPositiveDefiniteOverLongRuns) {
  {  // 20 minutes at 10 Hz on both streams: 24000 updates.
    SyntheticConfig c;
    c.duration_s = 1200.0;
    c.vo_rate_hz = 10.0;
    c.vo_offset_s = {0.0, 0.05};
    const io::AslDataset ds = MakeSyntheticData(c).dataset;
    ErrorStateEkf ekf(ds.sensors.Preintegration(), ds.sensors.cams);
    ekf.Initialize(TruthState(ds.ground_truth->front()), Matrix15d::Identity() * 1e-4);
    RunDirect(ds, &ekf, "nominal");
  }
  {  // Ill-conditioned: a near-perfect VO (1e-7 m, 1e-7 rad) against a prior of 1 m / 1 rad.
    io::SensorsConfig sensors = TestSensors();
    for (auto& cam : sensors.cams) {
      cam->vo_sigma_position_base = 1e-7;
      cam->vo_sigma_position_per_metre = 0.0;
      cam->vo_sigma_rotation = 1e-7;
    }
    SyntheticConfig c;
    c.duration_s = 120.0;
    c.vo_rate_hz = 10.0;
    c.vo_offset_s = {0.0, 0.05};
    const io::AslDataset ds = MakeSyntheticData(c, sensors).dataset;
    ErrorStateEkfOptions o;
    o.gating = false;
    ErrorStateEkf ekf(ds.sensors.Preintegration(), ds.sensors.cams, o);
    ekf.Initialize(TruthState(ds.ground_truth->front()), Matrix15d::Identity());
    RunDirect(ds, &ekf, "ill-conditioned");
  }
}

// ----------------------------------------------------------------------------------------------
// VO outage

TEST(ErrorStateEkfOutage, SigmaGrowsAndErrorStaysWithinThreeSigmaWhileVoIsOff60s) {
  // One stream only (vo0 at 1 Hz), off from 60 s to 120 s: pure IMU propagation for 60 s.
  int samples = 0, outside = 0;
  for (int seed = 1; seed <= 5; ++seed) {
    SyntheticConfig c;
    c.duration_s = 180.0;
    c.vo_enabled = {true, false};
    c.vo_off[0] = {{60.0, 120.0}};
    c.seed = 900 + seed;
    std::mt19937_64 rng(seed);
    EkfRunOptions options;
    c.initial_bias =
        testing::DrawBias(options.prior.gyro_bias_sigma, options.prior.accel_bias_sigma, &rng);
    const io::AslDataset ds = MakeSyntheticData(c).dataset;
    const EkfRunResult run = RunEkf(ds, options);
    const metrics::GroundTruthInterpolator gt(*ds.ground_truth);
    double sigma_before = 0.0, sigma_prev = 0.0, sigma_end = 0.0;
    bool monotone = true;
    for (const EkfStateRecord& r : run.states) {
      const double t = 1e-9 * (r.state.t_ns - c.t0_ns);
      const double sigma_p = r.sigma.segment<3>(kPos).norm();
      if (t <= 60.0) sigma_before = sigma_p;
      if (t <= 60.0 || t >= 120.0) continue;
      if (sigma_p < sigma_prev) monotone = false;
      sigma_prev = sigma_end = sigma_p;
      const Vector15d e = ErrorOf(r.state, gt.At(r.state.t_ns));
      for (int a = 0; a < 9; ++a) {
        ++samples;
        if (std::abs(e[a]) > 3.0 * r.sigma[a]) ++outside;
      }
    }
    EXPECT_TRUE(monotone) << "seed " << seed;
    EXPECT_GT(sigma_end, 10.0 * sigma_before) << "seed " << seed;
    std::printf("seed %d: position sigma %.4f m before the outage, %.3f m at its end\n", seed,
                sigma_before, sigma_end);
    // The first rows after the outage pass the gate (it has widened with the covariance).
    const auto first_after =
        std::find_if(run.updates.begin(), run.updates.end(),
                     [&](const VoUpdateResult& u) { return u.t_ns >= c.t0_ns + 120 * kSecond; });
    ASSERT_NE(first_after, run.updates.end());
    EXPECT_EQ(first_after->status, VoStatus::kAccepted);
  }
  // Per axis, |e| > 3 sigma has probability 0.27% for a consistent Gaussian; allow 1%.
  std::printf("outside 3 sigma: %d of %d\n", outside, samples);
  EXPECT_LT(outside, samples / 100);
}

// ----------------------------------------------------------------------------------------------
// IMU gaps

TEST(ErrorStateEkfGaps, GapIsBridgedCountedAndCovered) {
  SyntheticConfig c;
  c.duration_s = 40.0;
  c.seed = 77;
  io::AslDataset ds = MakeSyntheticData(c).dataset;
  // Remove 0.5 s of IMU samples from 20.2 s on (between two VO rows).
  const int64_t gap_begin = c.t0_ns + 20200 * 1000000LL;
  const int64_t gap_end = gap_begin + kSecond / 2;
  ds.imu.erase(
      std::remove_if(ds.imu.begin(), ds.imu.end(),
                     [&](const ImuSample& s) { return s.t_ns > gap_begin && s.t_ns < gap_end; }),
      ds.imu.end());
  const EkfRunResult run = RunEkf(ds, GtInitOptions());
  EXPECT_EQ(run.counts.imu_gaps, 1);
  EXPECT_EQ(run.counts.imu_max_gap_ns, gap_end - gap_begin);
  ASSERT_FALSE(run.warnings.empty());
  EXPECT_NE(run.warnings.front().find("gap"), std::string::npos);
  // Times exactly as in the CSV (1700000020.7 through a double prints ...700000048).
  ASSERT_EQ(c.t0_ns, 1700000000000000000LL);
  EXPECT_NE(run.warnings.front().find("IMU gap of 0.500000000 s before 1700000020.700000000 s"),
            std::string::npos)
      << run.warnings.front();
  // Sigma jumps across the gap and the error stays within it.
  const metrics::GroundTruthInterpolator gt(*ds.ground_truth);
  const auto after = std::find_if(run.states.begin(), run.states.end(),
                                  [&](const EkfStateRecord& r) { return r.state.t_ns >= gap_end; });
  ASSERT_NE(after, run.states.end());
  const EkfStateRecord& before = *(after - 1);
  EXPECT_EQ(before.state.t_ns, gap_begin);
  EXPECT_GT(after->sigma[kTheta], before.sigma[kTheta]);
  EXPECT_GT(after->sigma[kVel], before.sigma[kVel]);
  const Vector15d e = ErrorOf(after->state, gt.At(after->state.t_ns));
  for (int a = 0; a < 9; ++a) EXPECT_LT(std::abs(e[a]), 3.0 * after->sigma[a]) << a;
  // The filter is still healthy after it.
  EXPECT_EQ(run.counts.streams[0].rejected_gate + run.counts.streams[1].rejected_gate, 0);
}

TEST(ErrorStateEkfGaps, GapCarriesTheNoiseTheMissingSamplesWouldHave) {
  // From an exactly known state, 0.5 s of samples and a 0.5 s gap must give the same attitude and
  // velocity covariance to first order: the noise of continuous white noise over the interval
  // (sigma^2 * 0.5 s), not that of two samples.
  io::SensorsConfig sensors = TestSensors();
  sensors.imu.gyroscope_random_walk = 0.0;  // isolate the white noise
  sensors.imu.accelerometer_random_walk = 0.0;
  SyntheticConfig c;
  c.duration_s = 0.5;
  c.imu_noise = false;
  c.vo_enabled = {false, false};
  const io::AslDataset ds = MakeSyntheticData(c, sensors).dataset;
  Matrix15d P0 = Matrix15d::Zero();
  P0.bottomRightCorner<6, 6>().diagonal().setConstant(1e-20);
  ErrorStateEkf continuous(sensors.Preintegration(), sensors.cams);
  ErrorStateEkf gap(sensors.Preintegration(), sensors.cams);
  continuous.Initialize(TruthState(ds.ground_truth->front()), P0);
  gap.Initialize(TruthState(ds.ground_truth->front()), P0);
  for (const ImuSample& s : ds.imu) ASSERT_TRUE(continuous.Propagate(s));
  ASSERT_TRUE(gap.Propagate(ds.imu.front()));
  ASSERT_TRUE(gap.Propagate(ds.imu.back()));
  EXPECT_EQ(gap.GapCount(), 1);
  const Matrix15d Pc = continuous.CurrentCovariance();
  const Matrix15d Pg = gap.CurrentCovariance();
  const double sg = sensors.imu.gyroscope_noise_density,
               sa = sensors.imu.accelerometer_noise_density;
  for (int a = 0; a < 3; ++a) {
    EXPECT_NEAR(Pc(kTheta + a, kTheta + a), sg * sg * 0.5, 0.05 * sg * sg * 0.5);
    EXPECT_NEAR(Pg(kTheta + a, kTheta + a), sg * sg * 0.5, 0.05 * sg * sg * 0.5);
    // Velocity: sigma_a^2 * 0.5 s plus the attitude noise acting on gravity (~9.8 m/s^2 lever),
    // the same in both; within 15% of each other.
    EXPECT_NEAR(Pg(kVel + a, kVel + a), Pc(kVel + a, kVel + a), 0.15 * Pc(kVel + a, kVel + a));
    EXPECT_GT(Pc(kVel + a, kVel + a), 0.9 * sa * sa * 0.5);
  }
}

// ----------------------------------------------------------------------------------------------
// Out-of-order and late VO rows (StreamingEkf)

struct Arrival {
  int64_t arrival_ns;
  bool is_imu;
  size_t index;
  int camera;
};

// Pushes the dataset with every VO row arriving `delay_ns` after its timestamp.
EkfRunResult RunWithDelay(const io::AslDataset& ds, int64_t delay_ns, int64_t window_ns,
                          const metrics::GroundTruthInterpolator& gt) {
  EkfRunOptions options = GtInitOptions();
  options.latency_window_ns = window_ns;
  StreamingEkf ekf(ds.sensors, options, &gt);
  std::vector<Arrival> arrivals;
  for (size_t k = 0; k < ds.imu.size(); ++k) arrivals.push_back({ds.imu[k].t_ns, true, k, -1});
  for (int cam = 0; cam < 2; ++cam)
    for (size_t k = 0; k < ds.vo[cam].size(); ++k)
      arrivals.push_back({ds.vo[cam][k].t_ns + delay_ns, false, k, cam});
  std::stable_sort(arrivals.begin(), arrivals.end(), [](const Arrival& a, const Arrival& b) {
    return a.arrival_ns < b.arrival_ns || (a.arrival_ns == b.arrival_ns && a.is_imu && !b.is_imu);
  });
  for (const Arrival& a : arrivals) {
    if (a.is_imu) {
      ekf.PushImu(ds.imu[a.index]);
    } else {
      ekf.PushVo(ds.vo[a.camera][a.index]);
    }
  }
  ekf.Finish();
  return ekf.TakeResult();
}

TEST(StreamingEkf, LateRowsInsideTheLatencyWindowAreFusedAtTheirOwnTime) {
  SyntheticConfig c;
  c.duration_s = 20.0;
  c.vo_offset_s = {0.0123, 0.5077};  // between IMU samples: interpolated instants
  const io::AslDataset ds = MakeSyntheticData(c).dataset;
  const metrics::GroundTruthInterpolator gt(*ds.ground_truth);
  const EkfRunResult on_time = RunWithDelay(ds, 0, 0, gt);
  const EkfRunResult delayed = RunWithDelay(ds, 30 * 1000000LL, 50 * 1000000LL, gt);
  ASSERT_EQ(on_time.states.size(), delayed.states.size());
  EXPECT_EQ(delayed.counts.streams[0].rejected_late, 0);
  EXPECT_EQ(delayed.counts.streams[0].accepted, on_time.counts.streams[0].accepted);
  EXPECT_GT(on_time.counts.streams[0].accepted, 15);
  // Same rows, same instants, same order: the same estimate.
  const NavState& a = on_time.states.back().state;
  const NavState& b = delayed.states.back().state;
  EXPECT_EQ(a.t_ns, b.t_ns);
  EXPECT_LT(Local(a, b).norm(), 1e-12);
}

TEST(StreamingEkf, RowsOlderThanTheFilterTimeAreRejectedAsLateAndCounted) {
  SyntheticConfig c;
  c.duration_s = 20.0;
  const io::AslDataset ds = MakeSyntheticData(c).dataset;
  const metrics::GroundTruthInterpolator gt(*ds.ground_truth);
  // 30 ms late with no latency window: every row is older than the filter when it arrives,
  // except a row at the very last IMU instant (the filter is still there when it comes).
  const EkfRunResult run = RunWithDelay(ds, 30 * 1000000LL, 0, gt);
  const int64_t last_imu = ds.imu.back().t_ns;
  int older = 0;
  for (const auto& stream : ds.vo)
    for (const io::VoMeasurement& row : stream) older += row.t_ns < last_imu ? 1 : 0;
  EXPECT_GT(older, 30);
  EXPECT_EQ(run.counts.streams[0].rejected_late + run.counts.streams[1].rejected_late, older);
  for (const VoUpdateResult& u : run.updates) {
    if (u.t_ns < last_imu) {
      EXPECT_EQ(u.status, VoStatus::kRejectedLate);
    } else {
      EXPECT_EQ(u.status, VoStatus::kAccepted);
    }
  }
}

TEST(StreamingEkf, RowsArrivingOutOfOrderAreSortedInsideTheWindow) {
  SyntheticConfig c;
  c.duration_s = 10.0;
  c.vo_rate_hz = 4.0;
  c.vo_offset_s = {0.0, 0.125};
  const io::AslDataset ds = MakeSyntheticData(c).dataset;
  const metrics::GroundTruthInterpolator gt(*ds.ground_truth);
  EkfRunOptions options = GtInitOptions();
  options.latency_window_ns = 400 * 1000000LL;
  StreamingEkf swapped(ds.sensors, options, &gt);
  StreamingEkf ordered(ds.sensors, options, &gt);
  // vo1 rows pushed before the vo0 rows that precede them in time (each pair swapped).
  std::vector<io::VoMeasurement> rows;
  for (size_t k = 0; k < ds.vo[0].size(); ++k) {
    rows.push_back(ds.vo[0][k]);
    if (k < ds.vo[1].size()) rows.push_back(ds.vo[1][k]);
  }
  size_t next = 0;
  for (const ImuSample& s : ds.imu) {
    swapped.PushImu(s);
    ordered.PushImu(s);
    // Rows are delivered 200 ms after their time, pairs in reverse order.
    while (next + 1 < rows.size() && rows[next + 1].t_ns + 200 * 1000000LL <= s.t_ns) {
      swapped.PushVo(rows[next + 1]);
      swapped.PushVo(rows[next]);
      ordered.PushVo(rows[next]);
      ordered.PushVo(rows[next + 1]);
      next += 2;
    }
  }
  swapped.Finish();
  ordered.Finish();
  const EkfRunResult& a = swapped.Result();
  const EkfRunResult& b = ordered.Result();
  EXPECT_EQ(a.counts.streams[0].rejected_late + a.counts.streams[1].rejected_late, 0);
  EXPECT_GT(a.counts.streams[0].accepted, 30);
  ASSERT_EQ(a.states.size(), b.states.size());
  EXPECT_LT(Local(a.states.back().state, b.states.back().state).norm(), 1e-12);
}

// ----------------------------------------------------------------------------------------------
// Runner: empty, late-starting streams, bad samples

TEST(EkfRunner, EmptyVoStreams) {
  SyntheticConfig c;
  c.duration_s = 5.0;
  c.vo_enabled = {false, false};
  const io::AslDataset ds = MakeSyntheticData(c).dataset;
  // --init vo has nothing to start from: a clear error, not a silent empty run.
  try {
    RunEkf(ds, EkfRunOptions());
    FAIL() << "expected EkfInputError";
  } catch (const EkfInputError& e) {
    EXPECT_NE(std::string(e.what()).find("VO streams"), std::string::npos) << e.what();
  }
  // --init groundtruth: IMU-only dead reckoning over every sample, no updates.
  const EkfRunResult run = RunEkf(ds, GtInitOptions());
  EXPECT_EQ(run.states.size(), ds.imu.size());
  EXPECT_TRUE(run.updates.empty());
  EXPECT_EQ(run.counts.imu_propagated, static_cast<int>(ds.imu.size()));
  // And without ground truth either: refused.
  io::AslDataset no_gt = ds;
  no_gt.ground_truth.reset();
  EXPECT_THROW(RunEkf(no_gt, GtInitOptions()), EkfInputError);
}

TEST(EkfRunner, StreamStartingLateIsFusedFromItsFirstRow) {
  // Visible blinded for the first 30 s (as in the thesis' washout), thermal throughout.
  SyntheticConfig c;
  c.duration_s = 60.0;
  c.vo_off[0] = {{0.0, 30.0}};
  const io::AslDataset ds = MakeSyntheticData(c).dataset;
  const EkfRunResult run = RunEkf(ds, EkfRunOptions());
  EXPECT_EQ(run.counts.streams[0].rows, 31);          // 30 s to 60 s inclusive
  EXPECT_EQ(run.counts.streams[1].used_for_init, 1);  // the thermal row at 0.5 s started it
  EXPECT_GE(run.counts.streams[0].accepted, 30);
  const auto first_visible = std::find_if(run.updates.begin(), run.updates.end(),
                                          [](const VoUpdateResult& u) { return u.stream == 0; });
  ASSERT_NE(first_visible, run.updates.end());
  EXPECT_EQ(first_visible->status, VoStatus::kAccepted);
  EXPECT_EQ(first_visible->t_ns, ds.vo[0].front().t_ns);
  // Nothing is output before the filter starts (the first thermal row at 0.5 s).
  EXPECT_EQ(run.states.front().state.t_ns, ds.vo[1].front().t_ns);
  EXPECT_EQ(run.counts.imu_before_init, 100);
}

TEST(EkfRunner, NonFiniteAndNonIncreasingImuSamplesAreDroppedAndCounted) {
  SyntheticConfig c;
  c.duration_s = 3.0;
  const io::AslDataset ds = MakeSyntheticData(c).dataset;
  const metrics::GroundTruthInterpolator gt(*ds.ground_truth);
  StreamingEkf ekf(ds.sensors, GtInitOptions(), &gt);
  for (size_t k = 0; k < ds.imu.size(); ++k) {
    ekf.PushImu(ds.imu[k]);
    if (k == 100) {
      ImuSample bad = ds.imu[k + 1];
      bad.gyro.x() = std::numeric_limits<double>::quiet_NaN();
      ekf.PushImu(bad);        // not finite
      ekf.PushImu(ds.imu[k]);  // repeated timestamp
    }
  }
  ekf.Finish();
  EXPECT_EQ(ekf.Result().counts.imu_rejected, 2);
  EXPECT_EQ(ekf.Result().states.size(), ds.imu.size());
  EXPECT_TRUE(ekf.Result().states.back().state.p_T_I.allFinite());
}

TEST(ChiSquare, QuantilesMatchKnownValues) {
  EXPECT_NEAR(ChiSquareQuantile(0.95, 1), 3.841458820694124, 1e-9);
  EXPECT_NEAR(ChiSquareQuantile(0.999, 6), 22.457744484825323, 1e-8);
  EXPECT_NEAR(ChiSquareQuantile(0.025, 375), 323.3, 0.1);  // Wilson-Hilferty check, large dof
  // 6 dof (even): closed form 1 - exp(-x/2) (1 + x/2 + x^2/8).
  for (double x : {0.5, 3.0, 12.6, 30.0})
    EXPECT_NEAR(ChiSquareCdf(x, 6), 1 - std::exp(-x / 2) * (1 + x / 2 + x * x / 8), 1e-13);
}

}  // namespace
}  // namespace dualspec::filter
