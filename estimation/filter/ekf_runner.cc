#include "estimation/filter/ekf_runner.h"

#include <glog/logging.h>

#include <Eigen/Cholesky>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

#include "estimation/filter/chi_square.h"
#include "estimation/filter/thesis_ekf.h"
#include "estimation/io/atomic_file.h"
#include "estimation/io/error.h"
#include "estimation/io/numbers.h"
#include "estimation/io/tum.h"
#include "estimation/models/geometry/so3.h"

namespace dualspec::filter {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

ImuSample Interpolate(const ImuSample& a, const ImuSample& b, int64_t t_ns) {
  const double w = static_cast<double>(t_ns - a.t_ns) / static_cast<double>(b.t_ns - a.t_ns);
  ImuSample s;
  s.t_ns = t_ns;
  s.gyro = (1.0 - w) * a.gyro + w * b.gyro;
  s.accel = (1.0 - w) * a.accel + w * b.accel;
  return s;
}

bool IsPositiveFinite(double x) { return std::isfinite(x) && x > 0.0; }

void AppendNumber(std::string* line, double x) {
  char buf[40];
  std::snprintf(buf, sizeof(buf), "%.9g", x);
  line->append(buf);
}

}  // namespace

std::string InitPrior::Validate() const {
  std::ostringstream why;
  const struct {
    const char* name;
    double value;
  } sigmas[] = {{"velocity_sigma", velocity_sigma},       {"gyro_bias_sigma", gyro_bias_sigma},
                {"accel_bias_sigma", accel_bias_sigma},   {"gt_attitude_sigma", gt_attitude_sigma},
                {"gt_position_sigma", gt_position_sigma}, {"gt_velocity_sigma", gt_velocity_sigma}};
  for (const auto& s : sigmas)
    if (!IsPositiveFinite(s.value)) why << s.name << " must be positive (got " << s.value << "); ";
  std::string s = why.str();
  if (!s.empty()) s.resize(s.size() - 2);
  return s;
}

std::string StaticInitOptions::Validate() const {
  std::string why = detector.Validate();
  if (!(std::isfinite(zero_velocity_sigma) && zero_velocity_sigma > 0.0)) {
    if (!why.empty()) why += "; ";
    why += "zero_velocity_sigma must be positive";
  }
  if (!(std::isfinite(confirm_span_s) && confirm_span_s >= 0.0)) {
    if (!why.empty()) why += "; ";
    why += "confirm_span_s must be >= 0";
  }
  return why;
}

std::string EkfRunOptions::Validate() const {
  std::string why = ekf.Validate();
  const std::string prior_why = prior.Validate();
  const auto append = [&why](const std::string& s) {
    if (s.empty()) return;
    if (!why.empty()) why += "; ";
    why += s;
  };
  append(prior_why);
  const std::string static_why = static_init.Validate();
  if (!static_why.empty()) append("static_init: " + static_why);
  if (reinit_after_rejections < 0) append("reinit_after_rejections must be >= 0");
  if (latency_window_ns < 0) append("latency_window_ns must be >= 0");
  if (!(std::isfinite(covariance_record_interval_s) && covariance_record_interval_s >= 0.0))
    append("covariance_record_interval_s must be >= 0");
  return why;
}

std::unique_ptr<NavigationFilter> MakeFilter(const io::SensorsConfig& sensors,
                                             const EkfRunOptions& options) {
  const PreintegrationParams imu = sensors.Preintegration();
  const std::string why = imu.Validate();
  if (!why.empty()) throw EkfInputError("sensors.yaml: invalid IMU parameters: " + why);
  if (options.variant == FilterVariant::kThesis)
    return std::make_unique<ThesisEkf>(imu, sensors.cams);
  return std::make_unique<ErrorStateEkf>(imu, sensors.cams, options.ekf);
}

StreamingEkf::StreamingEkf(const io::SensorsConfig& sensors, const EkfRunOptions& options,
                           const metrics::GroundTruthInterpolator* ground_truth)
    : sensors_(sensors), options_(options), ground_truth_(ground_truth) {
  const std::string why = options.Validate();
  if (!why.empty()) throw EkfInputError("invalid filter options: " + why);
  if (options.init == InitMode::kGroundTruth && (ground_truth == nullptr || ground_truth->Empty()))
    throw EkfInputError(
        "--init groundtruth needs ground truth (state_groundtruth_estimate0/data.csv)");
  filter_ = MakeFilter(sensors, options);
  ekf_ = dynamic_cast<ErrorStateEkf*>(filter_.get());
  if (ekf_ != nullptr && options.static_init.mode == StaticInitMode::kAuto) {
    StationarityOptions detector = options.static_init.detector;
    detector.accel_bias_sigma = options.prior.accel_bias_sigma;
    static_start_.emplace(sensors.imu, sensors.gravity_T.norm(), detector);
  }
  tilt_gate_threshold_ = ChiSquareQuantile(options.ekf.gate_probability, 2.0);
  confirm_threshold_ = ChiSquareQuantile(options.ekf.gate_probability, 3.0);
  result_.filter_name = filter_->Name();
  result_.error_dim = filter_->ErrorDim();
  gap_threshold_ns_ =
      static_cast<int64_t>(std::llround(options.ekf.gap_factor * sensors.imu.SamplePeriod() * 1e9));
  covariance_interval_ns_ =
      static_cast<int64_t>(std::llround(options.covariance_record_interval_s * 1e9));
}

void StreamingEkf::Reserve(size_t imu_samples) {
  result_.states.reserve(imu_samples);
  const double period_s = sensors_.imu.SamplePeriod();
  const double record_s = std::max(options_.covariance_record_interval_s, period_s);
  result_.covariances.reserve(static_cast<size_t>(imu_samples * period_s / record_s) + 2);
}

void StreamingEkf::Warn(const std::string& message) {
  ++result_.counts.warnings;
  if (result_.warnings.size() < options_.max_warnings) result_.warnings.push_back(message);
}

void StreamingEkf::PushImu(const ImuSample& sample) {
  EkfRunCounts& counts = result_.counts;
  ++counts.imu_samples;
  if (!sample.gyro.allFinite() || !sample.accel.allFinite()) {
    ++counts.imu_rejected;
    Warn("IMU sample at " + io::FormatNanosecondsAsSeconds(sample.t_ns) +
         " s is not finite: dropped");
    return;
  }
  if (have_newest_imu_ && sample.t_ns <= newest_imu_ns_) {
    ++counts.imu_rejected;
    Warn("IMU sample at " + io::FormatNanosecondsAsSeconds(sample.t_ns) +
         " s does not follow the previous one (" + io::FormatNanosecondsAsSeconds(newest_imu_ns_) +
         " s): dropped");
    return;
  }
  if (have_newest_imu_) {
    const int64_t gap = sample.t_ns - newest_imu_ns_;
    if (gap > gap_threshold_ns_) {
      ++counts.imu_gaps;
      counts.imu_max_gap_ns = std::max(counts.imu_max_gap_ns, gap);
      Warn("IMU gap of " + io::FormatNanosecondsAsSeconds(gap) + " s before " +
           io::FormatNanosecondsAsSeconds(sample.t_ns) +
           " s: bridged with the noise of the whole gap");
    }
  }
  newest_imu_ns_ = sample.t_ns;
  have_newest_imu_ = true;
  imu_queue_.push_back(sample);
  int64_t up_to = newest_imu_ns_ - options_.latency_window_ns;
  if (static_start_ && !static_start_->Ended()) {
    // During the static start a sample waits until the detector knows whether it is at rest.
    static_start_->Push(sample);
    up_to = std::min(up_to, static_start_->DecidedUntilNs());
  }
  Drain(up_to);
}

void StreamingEkf::PushVo(const io::VoMeasurement& row) {
  VoUpdateResult late;
  late.t_ns = row.t_ns;
  late.stream = row.camera;
  late.nis = kNaN;
  if (row.camera < 0 || row.camera >= io::kDatasetCameras) {
    late.status = VoStatus::kRejectedInvalid;
    Record(late);
    return;
  }
  ++result_.counts.streams[row.camera].rows;
  if (have_prev_imu_ && row.t_ns < prev_imu_.t_ns) {
    late.status = VoStatus::kRejectedLate;
    Record(late);
    return;
  }
  pending_vo_.emplace(row.t_ns, row);
}

void StreamingEkf::Drain(int64_t up_to_ns) {
  while (!imu_queue_.empty() && imu_queue_.front().t_ns <= up_to_ns) {
    const ImuSample sample = imu_queue_.front();
    imu_queue_.pop_front();
    ProcessImu(sample);
  }
}

std::vector<io::VoMeasurement> StreamingEkf::PopPendingAt(int64_t t_ns) {
  std::vector<io::VoMeasurement> rows;
  const auto range = pending_vo_.equal_range(t_ns);
  for (auto it = range.first; it != range.second; ++it) rows.push_back(it->second);
  pending_vo_.erase(range.first, range.second);
  return rows;
}

void StreamingEkf::HandlePendingAtCurrentTime() {
  if (!have_prev_imu_ || pending_vo_.empty() || pending_vo_.begin()->first != prev_imu_.t_ns)
    return;
  const bool was_initialised = filter_->Initialized();
  HandleGroup(PopPendingAt(prev_imu_.t_ns), prev_imu_);
  if (!was_initialised && filter_->Initialized()) {
    // The filter started at this IMU sample (a VO row at its instant): it is the first output.
    --result_.counts.imu_before_init;
    ++result_.counts.imu_propagated;
    record_pending_ = true;
  }
}

void StreamingEkf::ProcessImu(const ImuSample& sample) {
  EkfRunCounts& counts = result_.counts;
  HandlePendingAtCurrentTime();
  EmitStateRecord();
  // VO rows between the previous sample and this one: fused at their own time, with an IMU
  // sample interpolated there.
  while (!pending_vo_.empty() && pending_vo_.begin()->first < sample.t_ns) {
    const int64_t t = pending_vo_.begin()->first;
    const std::vector<io::VoMeasurement> rows = PopPendingAt(t);
    if (!have_prev_imu_) {
      for (const io::VoMeasurement& row : rows)
        Record({row.t_ns, row.camera, VoStatus::kNoImu, kNaN});
      continue;
    }
    const ImuSample at = Interpolate(prev_imu_, sample, t);
    if (filter_->Initialized()) filter_->Propagate(at);
    HandleGroup(rows, at);
  }
  if (filter_->Initialized()) {
    if (filter_->Propagate(sample)) {
      ++counts.imu_propagated;
      record_pending_ = true;
      ApplyStaticStart(sample);
    } else {
      ++counts.imu_rejected;
    }
  } else if (options_.init == InitMode::kGroundTruth && InitializeFromGroundTruth(sample)) {
    ++counts.imu_propagated;
    record_pending_ = true;
    ApplyStaticStart(sample);
  } else {
    ++counts.imu_before_init;
  }
  // Only while rejected rows are held: their checks use the rotation between them, from any
  // starting attitude, so a run without rejections does not integrate at all.
  if (have_prev_imu_ && !recent_rejections_.empty()) {
    if (sample.t_ns - prev_imu_.t_ns > gap_threshold_ns_) {
      recent_rejections_.clear();  // the gyro did not see the gap
    } else {
      R_gyro_ = GyroAttitudeAt(sample);
      if (++gyro_steps_ % 1000 == 0) R_gyro_ = ProjectToSO3(R_gyro_);
    }
  }
  prev_imu_ = sample;
  have_prev_imu_ = true;
}

Eigen::Matrix3d StreamingEkf::GyroAttitudeAt(const ImuSample& at) const {
  // R_gyro_ is at the last processed sample; a row lies between it and the next one.
  if (!have_prev_imu_ || at.t_ns <= prev_imu_.t_ns) return R_gyro_;
  return R_gyro_ * ExpSO3<double>(0.5e-9 * static_cast<double>(at.t_ns - prev_imu_.t_ns) *
                                  (prev_imu_.gyro + at.gyro));
}

bool StreamingEkf::AgreesWithARecentRejection(const io::VoMeasurement& row,
                                              const Eigen::Matrix3d& R_gyro) const {
  const VoPoseOfImu pose = ImuPoseFromVo(row, *sensors_.cams[row.camera]);
  const double variance = pose.covariance.topLeftCorner<3, 3>().trace() / 3.0;
  // The raw gyro: the filter's bias may be what went wrong; its prior sigma bounds the true one.
  const double bias_sigma = options_.prior.gyro_bias_sigma;
  for (const RejectedRow& earlier : recent_rejections_) {
    const double dt = 1e-9 * static_cast<double>(row.t_ns - earlier.t_ns);
    const Eigen::Matrix3d predicted = earlier.R_T_I * earlier.R_gyro.transpose() * R_gyro;
    const Eigen::Vector3d e = LogSO3<double>(predicted.transpose() * pose.R_T_I);
    const double total = variance + earlier.rotation_variance + bias_sigma * bias_sigma * dt * dt;
    if (e.squaredNorm() / total <= confirm_threshold_) return true;
  }
  return false;
}

void StreamingEkf::PruneRejections(int64_t now_ns) {
  constexpr int64_t kWindowNs = 4'000'000'000;  // the gyro bias prior allows ~0.04 rad in that
  while (!recent_rejections_.empty() && now_ns - recent_rejections_.front().t_ns > kWindowNs)
    recent_rejections_.pop_front();
}

void StreamingEkf::RememberRejection(const io::VoMeasurement& row, const Eigen::Matrix3d& R_gyro) {
  const VoPoseOfImu pose = ImuPoseFromVo(row, *sensors_.cams[row.camera]);
  recent_rejections_.push_back(
      {row.t_ns, pose.R_T_I, pose.covariance.topLeftCorner<3, 3>().trace() / 3.0, R_gyro});
}

void StreamingEkf::ConfirmStaticStart(const io::VoMeasurement& row) {
  if (static_confirmed_ || !static_start_ || static_start_->Ended() ||
      !static_start_->IsStatic(row.t_ns) || row.camera < 0 || row.camera >= io::kDatasetCameras ||
      !sensors_.cams[row.camera])
    return;
  const VoPoseOfImu pose = ImuPoseFromVo(row, *sensors_.cams[row.camera]);
  if (!pose.p_T_I.allFinite() || !pose.covariance.allFinite()) return;
  const Eigen::Matrix3d cov = pose.covariance.block<3, 3>(kPos, kPos);
  if (have_rest_reference_) {
    const double span_s = 1e-9 * static_cast<double>(row.t_ns - rest_reference_ns_);
    if (span_s < options_.static_init.confirm_span_s) return;
    const Eigen::Vector3d d = pose.p_T_I - rest_reference_p_;
    const Eigen::LLT<Eigen::Matrix3d> llt(cov + rest_reference_cov_);
    if (llt.info() == Eigen::Success && d.dot(llt.solve(d)) <= confirm_threshold_) {
      static_confirmed_ = true;
      return;
    }
    // Moving, or one of the two rows is an outlier: twice in a row is motion.
    if (++confirm_failures_ >= 2 && ekf_ != nullptr && ekf_->Initialized()) {
      AbandonStaticStart(prev_imu_.t_ns,
                         "two VO rows " +
                             io::FormatNanosecondsAsSeconds(row.t_ns - rest_reference_ns_) +
                             " s apart disagree with the rest");
      return;
    }
  }
  have_rest_reference_ = true;
  rest_reference_ns_ = row.t_ns;
  rest_reference_p_ = pose.p_T_I;
  rest_reference_cov_ = cov;
}

void StreamingEkf::ApplyStaticStart(const ImuSample& sample) {
  if (!static_start_ || ekf_ == nullptr || !static_start_->IsStatic(sample.t_ns)) return;
  EkfRunCounts& counts = result_.counts;
  counts.static_start = true;
  counts.static_start_end_ns = static_start_->StaticUntilNs();
  double nis = 0.0;
  if (ekf_->UpdateZeroVelocity(options_.static_init.zero_velocity_sigma, &nis)) {
    ++counts.zero_velocity_updates;
    return;
  }
  ++counts.zero_velocity_rejected;
  char nis_text[32];
  std::snprintf(nis_text, sizeof(nis_text), "%.1f", nis);
  AbandonStaticStart(prev_imu_.t_ns, "zero-velocity update at " +
                                         io::FormatNanosecondsAsSeconds(sample.t_ns) +
                                         " s rejected by the gate (NIS " + nis_text + ")");
}

void StreamingEkf::AbandonStaticStart(int64_t last_static_ns, const std::string& why) {
  // The filter finds the rig moving where the detector saw rest: a motion too smooth for its
  // window (or uniform). The phase ends, and the velocity and accelerometer bias, which the
  // zero-velocity updates may have pulled wrong, get their prior uncertainty back.
  static_start_->EndAt(last_static_ns);
  result_.counts.static_start_end_ns = static_start_->StaticUntilNs();
  if (result_.counts.zero_velocity_updates == 0) {
    Warn(why + ": no static start");
    return;
  }
  const InitPrior& prior = options_.prior;
  ekf_->InflateCovariance(kVel, prior.velocity_sigma);
  ekf_->InflateCovariance(kBa, prior.accel_bias_sigma);
  Warn(why + ": the static start ends at " +
       io::FormatNanosecondsAsSeconds(result_.counts.static_start_end_ns) +
       " s (velocity and accelerometer bias sigma re-opened)");
}

VoStatus StreamingEkf::InitializeFromVo(const io::VoMeasurement& row, const ImuSample& sample_at_t,
                                        double* nis) {
  *nis = kNaN;
  if (row.camera < 0 || row.camera >= io::kDatasetCameras || !sensors_.cams[row.camera])
    return VoStatus::kRejectedInvalid;
  const VoPoseOfImu pose = ImuPoseFromVo(row, *sensors_.cams[row.camera]);
  if (!pose.R_T_I.allFinite() || !pose.p_T_I.allFinite() || !pose.covariance.allFinite())
    return VoStatus::kRejectedInvalid;
  const InitPrior& prior = options_.prior;
  if (static_start_ && static_start_->IsStatic(row.t_ns)) {
    // At rest the accelerometer measures -R_T_I^T g + b_a: a row whose attitude tilts gravity
    // away from it by more than its sigma and the bias prior allow (a gross outlier) does not
    // initialise the filter. Held samples after the row give the mean (static_init window / 5).
    std::vector<ImuSample> rest{sample_at_t};
    const int64_t span_ns =
        static_cast<int64_t>(std::llround(0.2 * options_.static_init.detector.window_s * 1e9));
    for (const ImuSample& s : imu_queue_) {
      if (s.t_ns <= row.t_ns) continue;
      if (s.t_ns > row.t_ns + span_ns || !static_start_->IsStatic(s.t_ns)) break;
      rest.push_back(s);
    }
    const double g = sensors_.gravity_T.norm();
    if (rest.size() >= 3 && g > 0.0) {
      const Eigen::Vector3d up_meas =
          (pose.R_T_I * MeanSpecificForce(rest.begin(), rest.end())).normalized();
      const Eigen::Vector3d up = -sensors_.gravity_T / g;
      const double angle = std::atan2(up_meas.cross(up).norm(), up_meas.dot(up));
      const double sigma_noise =
          sensors_.imu.AccelDiscreteSigma(sensors_.imu.SamplePeriod()) / std::sqrt(rest.size());
      const double var =
          pose.covariance.topLeftCorner<3, 3>().diagonal().maxCoeff() +
          (prior.accel_bias_sigma * prior.accel_bias_sigma + sigma_noise * sigma_noise) / (g * g);
      *nis = angle * angle / var;  // chi-square, 2 dof (the two tilt axes)
      if (*nis > tilt_gate_threshold_) return VoStatus::kRejectedGate;
    }
  }
  NavState x;
  x.t_ns = row.t_ns;
  x.R_T_I = pose.R_T_I;
  x.p_T_I = pose.p_T_I;
  Matrix15d P = Matrix15d::Zero();
  P.topLeftCorner<6, 6>() = pose.covariance;
  P.block<3, 3>(kVel, kVel).diagonal().setConstant(prior.velocity_sigma * prior.velocity_sigma);
  P.block<3, 3>(kBg, kBg).diagonal().setConstant(prior.gyro_bias_sigma * prior.gyro_bias_sigma);
  P.block<3, 3>(kBa, kBa).diagonal().setConstant(prior.accel_bias_sigma * prior.accel_bias_sigma);
  filter_->Initialize(x, P);
  filter_->Propagate(sample_at_t);  // anchors the IMU integration at the row's time
  ++result_.counts.initialisations;
  consecutive_rejections_ = 0;
  recent_rejections_.clear();
  return VoStatus::kUsedForInit;
}

bool StreamingEkf::InitializeFromGroundTruth(const ImuSample& sample) {
  if (ground_truth_ == nullptr || !ground_truth_->Covers(sample.t_ns)) return false;
  const io::GroundTruthState g = ground_truth_->At(sample.t_ns);
  NavState x = NavStateFromGroundTruth(g);
  x.t_ns = sample.t_ns;
  const InitPrior& prior = options_.prior;
  Vector15d sigma;
  sigma << Eigen::Vector3d::Constant(prior.gt_attitude_sigma),
      Eigen::Vector3d::Constant(prior.gt_position_sigma),
      Eigen::Vector3d::Constant(prior.gt_velocity_sigma),
      Eigen::Vector3d::Constant(prior.gyro_bias_sigma),
      Eigen::Vector3d::Constant(prior.accel_bias_sigma);
  filter_->Initialize(x, sigma.cwiseAbs2().asDiagonal().toDenseMatrix());
  filter_->Propagate(sample);
  ++result_.counts.initialisations;
  consecutive_rejections_ = 0;
  return true;
}

void StreamingEkf::HandleGroup(const std::vector<io::VoMeasurement>& rows,
                               const ImuSample& sample_at_t) {
  for (const io::VoMeasurement& row : rows) ConfirmStaticStart(row);
  size_t first = 0;
  if (!filter_->Initialized()) {
    if (options_.init != InitMode::kVo) {
      for (const io::VoMeasurement& row : rows)
        Record({row.t_ns, row.camera, VoStatus::kBeforeInit, kNaN});
      return;
    }
    bool initialised = false;
    for (; first < rows.size() && !initialised; ++first) {
      double nis = kNaN;
      const VoStatus status = InitializeFromVo(rows[first], sample_at_t, &nis);
      initialised = status == VoStatus::kUsedForInit;
      Record({rows[first].t_ns, rows[first].camera, status, nis});
    }
    if (!initialised) return;
  }
  if (first >= rows.size()) return;
  const std::vector<io::VoMeasurement> rest(rows.begin() + first, rows.end());
  // The thesis filter stacks simultaneous rows (its four update cases); the gated filter takes
  // them one at a time so that a re-initialisation from one row does not discard the next.
  std::vector<VoUpdateResult> results;
  if (options_.variant == FilterVariant::kThesis) {
    results = filter_->Update(rest);
  } else {
    for (const io::VoMeasurement& row : rest) {
      VoUpdateResult r = filter_->Update({row}).front();
      double tilt_nis = kNaN;
      if (r.status == VoStatus::kRejectedGate) {
        ++consecutive_rejections_;
        // Two rows in a row that do not fit the rest (one may be an outlier) end it, and the
        // filter starts again from the second: it has held a wrong position for a while.
        if (consecutive_rejections_ >= 2 && static_start_ && ekf_ != nullptr &&
            !static_start_->Ended() && static_start_->IsStatic(row.t_ns)) {
          AbandonStaticStart(prev_imu_.t_ns, "2 VO rows in a row rejected by the gate at rest");
          if (InitializeFromVo(row, sample_at_t, &tilt_nis) == VoStatus::kUsedForInit) {
            Warn("re-initialised from vo" + std::to_string(row.camera) + " at " +
                 io::FormatNanosecondsAsSeconds(row.t_ns) + " s");
            r.status = VoStatus::kUsedForInit;
            results.push_back(r);
            continue;
          }
        }
        // A row with no agreeing partner waits for the next; after twice the count of rejections
        // it is taken all the same (rows too sparse to pair must not stop re-initialisation).
        PruneRejections(row.t_ns);
        const Eigen::Matrix3d R_gyro = GyroAttitudeAt(sample_at_t);
        const bool agrees = AgreesWithARecentRejection(row, R_gyro) ||
                            consecutive_rejections_ >= 2 * options_.reinit_after_rejections;
        RememberRejection(row, R_gyro);
        const int rejected = consecutive_rejections_;  // InitializeFromVo resets it
        if (options_.reinit_after_rejections > 0 &&
            consecutive_rejections_ >= options_.reinit_after_rejections && agrees &&
            InitializeFromVo(row, sample_at_t, &tilt_nis) == VoStatus::kUsedForInit) {
          Warn(std::to_string(rejected) +
               " consecutive VO rows rejected by the gate: re-initialised from vo" +
               std::to_string(row.camera) + " at " + io::FormatNanosecondsAsSeconds(row.t_ns) +
               " s");
          r.status = VoStatus::kUsedForInit;
        }
      } else if (r.status == VoStatus::kAccepted) {
        consecutive_rejections_ = 0;
        recent_rejections_.clear();
      }
      results.push_back(r);
    }
  }
  for (const VoUpdateResult& r : results) Record(r);
}

void StreamingEkf::Record(const VoUpdateResult& r) {
  result_.updates.push_back(r);
  if (r.stream < 0 || r.stream >= io::kDatasetCameras) return;
  EkfStreamCounts& c = result_.counts.streams[r.stream];
  switch (r.status) {
    case VoStatus::kAccepted:
      ++c.accepted;
      break;
    case VoStatus::kRejectedGate:
      ++c.rejected_gate;
      break;
    case VoStatus::kRejectedLate:
      ++c.rejected_late;
      break;
    case VoStatus::kBeforeInit:
      ++c.before_init;
      break;
    case VoStatus::kUsedForInit:
      ++c.used_for_init;
      break;
    case VoStatus::kNoImu:
      ++c.no_imu;
      break;
    case VoStatus::kRejectedInvalid:
      ++c.rejected_invalid;
      break;
  }
}

void StreamingEkf::EmitStateRecord() {
  if (!record_pending_) return;
  record_pending_ = false;
  const Eigen::MatrixXd P = filter_->Covariance();
  EkfStateRecord record;
  record.state = filter_->State();
  record.sigma = P.diagonal().cwiseSqrt();
  const int64_t t = record.state.t_ns;
  if (!have_cov_record_ || t - last_cov_record_ns_ >= covariance_interval_ns_) {
    result_.covariances.push_back({record.state, P});
    last_cov_record_ns_ = t;
    have_cov_record_ = true;
  }
  result_.states.push_back(std::move(record));
}

void StreamingEkf::Finish() {
  if (static_start_) static_start_->End();
  Drain(std::numeric_limits<int64_t>::max());
  HandlePendingAtCurrentTime();
  EmitStateRecord();
  for (const auto& [t, row] : pending_vo_) Record({t, row.camera, VoStatus::kNoImu, kNaN});
  pending_vo_.clear();
}

std::string PoorFitWarning(const EkfRunCounts& counts) {
  static_assert(io::kDatasetCameras == 2, "the per-stream check compares the two streams");
  const auto rows_of = [](const EkfStreamCounts& s) {
    return s.accepted + s.rejected_gate + s.used_for_init;
  };
  const auto misfit = [&](const EkfStreamCounts& s) {  // more than half of >= 10 rows
    return rows_of(s) >= 10 && 2 * s.rejected_gate > rows_of(s);
  };
  int rows = 0, rejected = 0, misfit_streams = 0;
  size_t misfit_stream = 0;
  for (size_t c = 0; c < counts.streams.size(); ++c) {
    rows += rows_of(counts.streams[c]);
    rejected += counts.streams[c].rejected_gate;
    if (misfit(counts.streams[c])) ++misfit_streams, misfit_stream = c;
  }
  // One stream the filter does not believe beside one it clearly does (>= 10 rows, under 20%
  // rejected): that stream's own calibration or file is off (a swapped quaternion in vo1, say),
  // whether or not the run as a whole passes. Otherwise the causes they share are named below.
  const EkfStreamCounts& other = counts.streams[1 - misfit_stream];
  if (misfit_streams == 1 && rows_of(other) >= 10 && 5 * other.rejected_gate < rows_of(other)) {
    const EkfStreamCounts& s = counts.streams[misfit_stream];
    const std::string c = std::to_string(misfit_stream);
    return "vo" + c + " does not fit this run (" + std::to_string(s.rejected_gate) + " of " +
           std::to_string(rows_of(s)) + " rows rejected by the gate; vo" +
           std::to_string(1 - misfit_stream) + " " + std::to_string(other.rejected_gate) + " of " +
           std::to_string(rows_of(other)) + "): do not trust vo" + c +
           ". Check sensors.yaml's cam" + c +
           " (T_imu_cam, the VO sigmas), the quaternion order of vo" + c +
           "/data.csv (w, x, y, z after the position) and that its timestamps share the IMU's "
           "clock";
  }
  const bool many_rejected = rows >= 10 && 2 * rejected > rows;
  if (!many_rejected && counts.initialisations <= 3) return "";
  return "the VO does not fit this run (" + std::to_string(rejected) + " of " +
         std::to_string(rows) + " rows rejected by the gate, " +
         std::to_string(counts.initialisations) +
         " initialisations): do not trust it. Check sensors.yaml: T_imu_cam (each camera's pose "
         "in the IMU frame, metres), the VO sigmas against the VO's real errors, gravity_T, the "
         "IMU noise figures; and that VO and IMU timestamps share one clock";
}

EkfRunResult RunEkf(const io::AslDataset& dataset, const EkfRunOptions& options) {
  if (dataset.imu.empty())
    throw EkfInputError(
        "no IMU samples (imu0/data.csv is empty or missing): the filter needs the IMU as its "
        "control input");
  if (options.init == InitMode::kVo && dataset.vo[0].empty() && dataset.vo[1].empty())
    throw EkfInputError(
        "both VO streams (vo0, vo1) are empty: there is no VO row to initialise the filter from "
        "(--init groundtruth starts from the ground truth instead)");
  const bool has_gt = dataset.ground_truth.has_value() && !dataset.ground_truth->empty();
  if (options.init == InitMode::kGroundTruth && !has_gt)
    throw EkfInputError(
        "--init groundtruth needs ground truth (state_groundtruth_estimate0/data.csv), and the "
        "dataset has none");
  const metrics::GroundTruthInterpolator ground_truth(has_gt ? *dataset.ground_truth
                                                             : std::vector<io::GroundTruthState>());
  StreamingEkf ekf(dataset.sensors, options, &ground_truth);
  ekf.Reserve(dataset.imu.size());

  // Merge by time; at equal times the IMU sample first (the filter reaches the instant, then the
  // VO rows of that instant update it), then vo0, then vo1.
  const std::vector<ImuSample>& imu = dataset.imu;
  size_t i = 0;
  std::array<size_t, io::kDatasetCameras> j{};
  while (true) {
    int next_vo = -1;
    for (int c = 0; c < io::kDatasetCameras; ++c) {
      if (j[c] >= dataset.vo[c].size()) continue;
      if (next_vo < 0 || dataset.vo[c][j[c]].t_ns < dataset.vo[next_vo][j[next_vo]].t_ns)
        next_vo = c;
    }
    if (i < imu.size() && (next_vo < 0 || imu[i].t_ns <= dataset.vo[next_vo][j[next_vo]].t_ns)) {
      ekf.PushImu(imu[i++]);
    } else if (next_vo >= 0) {
      io::VoMeasurement row = dataset.vo[next_vo][j[next_vo]++];
      row.camera = next_vo;
      ekf.PushVo(row);
    } else {
      break;
    }
  }
  ekf.Finish();
  EkfRunResult result = ekf.TakeResult();
  if (result.counts.initialisations == 0) {
    if (options.init == InitMode::kVo)
      throw EkfInputError(
          "no VO row could initialise the filter: every row lies outside the time span of "
          "imu0/data.csv");
    throw EkfInputError("the ground truth does not cover any sample of imu0/data.csv");
  }
  return result;
}

metrics::EkfMetrics EvaluateRun(const EkfRunResult& run,
                                const metrics::GroundTruthInterpolator& ground_truth) {
  std::vector<io::StampedPose> poses;
  poses.reserve(run.states.size());
  for (const EkfStateRecord& r : run.states) poses.push_back({r.state.t_ns, r.state.T_T_I()});
  metrics::EkfMetrics m;
  m.ate = metrics::ComputeAte(poses, ground_truth);
  m.nees = metrics::ComputeNees(run.covariances, ground_truth);
  return m;
}

std::string SigmaCsvHeader(int error_dim) {
  std::string h = "#timestamp [ns]";
  const char* axes[] = {"x", "y", "z"};
  const struct {
    const char* name;
    const char* unit;
  } blocks[] = {{"sigma_theta", "rad"},
                {"sigma_p", "m"},
                {"sigma_v", "m s^-1"},
                {"sigma_bg", "rad s^-1"},
                {"sigma_ba", "m s^-2"}};
  for (int b = 0; b < error_dim / 3; ++b)
    for (const char* a : axes)
      h += std::string(",") + blocks[b].name + "_" + a + " [" + blocks[b].unit + "]";
  return h + "\n";
}

void WriteEkfOutputs(const std::filesystem::path& out_dir, const EkfRunResult& run,
                     const metrics::EkfMetrics* metrics) {
  // Format and check everything first: a failure leaves no new file behind.
  std::vector<io::StampedPose> poses;
  poses.reserve(run.states.size());
  std::string sigma = SigmaCsvHeader(run.error_dim);
  // A smoother whose marginal covariances failed gives no sigma at all (it warns "sigma.csv and
  // NEES are left out"): the trajectory is still written, sigma.csv is not.
  const bool no_sigma = !run.states.empty() && std::all_of(run.states.begin(), run.states.end(),
                                                           [](const EkfStateRecord& r) {
                                                             return r.sigma.array().isNaN().all();
                                                           });
  for (const EkfStateRecord& r : run.states) {
    const bool state_finite = r.state.R_T_I.allFinite() && r.state.p_T_I.allFinite();
    const bool sigma_ok = no_sigma || (r.sigma.allFinite() && r.sigma.size() == run.error_dim);
    if (!state_finite || !sigma_ok) {
      // Say what the estimator said about it (e.g. a covariance it could not compute).
      const std::string said =
          run.warnings.empty() ? std::string() : " (" + run.warnings.front() + ")";
      throw io::OutputError(out_dir / (state_finite ? "sigma.csv" : "trajectory.tum"), 0,
                            std::string(state_finite ? "the 1-sigma" : "the state") + " at " +
                                io::FormatNanosecondsAsSeconds(r.state.t_ns) + " s is not finite" +
                                said + "; nothing was written",
                            "report this with the dataset");
    }
    poses.push_back({r.state.t_ns, r.state.T_T_I()});
    std::string line = std::to_string(r.state.t_ns);
    for (int k = 0; k < r.sigma.size(); ++k) {
      line += ',';
      AppendNumber(&line, r.sigma[k]);
    }
    sigma += line + '\n';
  }
  std::string updates = "#timestamp [ns],stream,status,accepted,nis\n";
  for (const VoUpdateResult& u : run.updates) {
    std::string line = std::to_string(u.t_ns) + ",vo" + std::to_string(u.stream) + "," +
                       VoStatusName(u.status) + "," +
                       (u.status == VoStatus::kAccepted ? "1" : "0") + ",";
    if (std::isfinite(u.nis)) {
      AppendNumber(&line, u.nis);
    } else {
      line += "nan";
    }
    updates += line + '\n';
  }
  const std::string metrics_yaml = metrics ? metrics::FormatMetricsYaml(*metrics) : std::string();

  io::WriteTum(out_dir / "trajectory.tum", poses);
  if (!no_sigma) io::WriteFileAtomically(out_dir / "sigma.csv", sigma);
  io::WriteFileAtomically(out_dir / "updates.csv", updates);
  if (metrics) io::WriteFileAtomically(out_dir / "metrics.yaml", metrics_yaml);
}

}  // namespace dualspec::filter
