// Runs a navigation filter over IMU and VO streams (docs/ekf.md, "Runner"):
//
//   StreamingEkf   the real-time front end: IMU samples and VO rows pushed in arrival order.
//                  IMU samples are held for `latency_window_ns` before they are processed, so a VO
//                  row that arrives up to that much after its timestamp is still fused at its own
//                  time (an IMU sample is interpolated there); a VO row older than the filter time
//                  when it arrives is rejected as late and counted. IMU samples that do not advance
//                  in time, or are not finite, are dropped and counted. IMU gaps longer than
//                  gap_factor nominal periods are bridged with the noise of the whole gap, counted
//                  and reported (warnings).
//   RunEkf         the offline run over an AslDataset: merges the streams by time and pushes them
//                  through a StreamingEkf (latency window 0).
//   WriteEkfOutputs  trajectory.tum, sigma.csv, updates.csv (+ metrics.yaml with ground truth).
//
// Initialisation: from the first VO row (--init vo; pose and its covariance from the row and its
// sigma, velocity zero with a stated sigma, biases zero with a stated sigma), re-initialised from
// a row after `reinit_after_rejections` consecutive gate rejections (a first row that was an
// outlier, or a diverged filter); or from ground truth at the first IMU sample it covers
// (--init groundtruth, as the thesis did).
//
// Static start (standard variant, StaticInitMode::kAuto): while a StaticStartDetector finds the
// rig at rest from the first IMU sample on, every propagated sample gets a zero-velocity
// pseudo-measurement; IMU samples wait until their status is known (about half a detector
// window), during that phase only. No rest at the start: nothing changes (docs/ekf.md, "Static
// start").
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "estimation/filter/error_state_ekf.h"
#include "estimation/filter/filter_types.h"
#include "estimation/filter/stationarity.h"
#include "estimation/io/asl_dataset.h"
#include "estimation/metrics/trajectory_metrics.h"

namespace dualspec::filter {

enum class FilterVariant { kStandard, kThesis };
enum class InitMode { kVo, kGroundTruth };

/// Prior of the initial state (1 sigma per axis).
struct InitPrior {
  // --init vo: attitude and position come from the VO row with its sigma (and lever arm).
  double velocity_sigma = 1.0;    ///< m/s: the first row says nothing about velocity
  double gyro_bias_sigma = 0.01;  ///< rad/s, about 2000 deg/h: a MEMS turn-on bias
  double accel_bias_sigma = 0.1;  ///< m/s^2
  // --init groundtruth: the ground truth state (biases included) with these sigmas; the bias
  // sigmas above apply.
  double gt_attitude_sigma = 1e-3;  ///< rad
  double gt_position_sigma = 1e-3;  ///< m
  double gt_velocity_sigma = 1e-3;  ///< m/s

  std::string Validate() const;
};

enum class StaticInitMode { kAuto, kOff };

/// Zero-velocity updates while the rig rests at the start (docs/ekf.md, "Static start"). Valid
/// when the target is static in the inertial frame (a lab mock-up, a docked target): zero
/// velocity of the IMU then means zero velocity relative to the target.
struct StaticInitOptions {
  StaticInitMode mode = StaticInitMode::kOff;  /// opt-in: see the assumption above
  /// Window, hop and quantile of the detector; its accel_bias_sigma is taken from InitPrior.
  StationarityOptions detector;
  /// Noise of the pseudo-measurement v_T_I = 0 (m/s per axis, one per IMU sample): what the
  /// detector's window cannot tell from rest.
  double zero_velocity_sigma = 0.01;
  /// The IMU cannot tell rest from smooth motion: VO rows this far apart (s) inside the IMU's
  /// rest must agree on the position; two disagreements in a row end the static start.
  double confirm_span_s = 1.0;

  std::string Validate() const;
};

struct EkfRunOptions {
  FilterVariant variant = FilterVariant::kStandard;
  InitMode init = InitMode::kVo;
  ErrorStateEkfOptions ekf;  ///< gate, covariance interval, gap_factor (gap_factor used by both)
  InitPrior prior;
  StaticInitOptions static_init;  ///< standard variant only
  /// Re-initialise from a VO row after this many consecutive gate rejections (0: never).
  int reinit_after_rejections = 5;
  /// StreamingEkf only: how long IMU samples wait for late VO rows, ns.
  int64_t latency_window_ns = 0;
  /// Full covariances are kept for NEES at most every this many seconds (0: at every sample).
  double covariance_record_interval_s = 0.1;
  /// Warnings kept verbatim (the rest are only counted).
  size_t max_warnings = 20;

  std::string Validate() const;
};

/// The filter output at one IMU sample (after any update at that instant).
struct EkfStateRecord {
  NavState state;
  Eigen::VectorXd sigma;  ///< sqrt(diag(P)): 15 (or 9 for the thesis filter) in error-state order
};

struct EkfStreamCounts {
  int rows = 0;  ///< VO rows received
  int accepted = 0;
  int rejected_gate = 0;
  int rejected_late = 0;
  int rejected_invalid = 0;
  int before_init = 0;
  int used_for_init = 0;
  int no_imu = 0;  ///< outside the IMU stream (before its first or after its last sample; the
                   ///< smoothers also count rows inside an IMU gap here)
};

struct EkfRunCounts {
  int imu_samples = 0;     ///< received
  int imu_propagated = 0;  ///< samples the filter advanced to
  int imu_before_init = 0;
  int imu_rejected = 0;  ///< not advancing in time, or not finite
  int imu_gaps = 0;      ///< intervals longer than gap_factor nominal periods
  int64_t imu_max_gap_ns = 0;
  std::array<EkfStreamCounts, io::kDatasetCameras> streams;
  int initialisations = 0;  ///< the first one included
  int warnings = 0;
  // Static start (zero counts when off or when the run starts moving).
  int zero_velocity_updates = 0;    ///< fused
  int zero_velocity_rejected = 0;   ///< by their gate (ends the static phase)
  bool static_start = false;        ///< a rest was detected at the start
  int64_t static_start_end_ns = 0;  ///< its last sample
};

struct EkfRunResult {
  std::string filter_name;
  int error_dim = 0;  ///< 15 or 9
  std::vector<EkfStateRecord> states;
  std::vector<metrics::NeesSample> covariances;  ///< every covariance_record_interval_s
  std::vector<VoUpdateResult> updates;           ///< one per VO row, in processing order
  EkfRunCounts counts;
  std::vector<std::string> warnings;  ///< the first max_warnings
};

/// Bad input for a run (no VO row to initialise from, no ground truth for --init groundtruth, an
/// empty IMU stream). Commands report it as bad input.
class EkfInputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Builds the filter of options.variant for `sensors`.
std::unique_ptr<NavigationFilter> MakeFilter(const io::SensorsConfig& sensors,
                                             const EkfRunOptions& options);

/// The real-time front end (see the file comment).
class StreamingEkf {
 public:
  /// `ground_truth` is needed (non-empty) for InitMode::kGroundTruth and must outlive this.
  StreamingEkf(const io::SensorsConfig& sensors, const EkfRunOptions& options,
               const metrics::GroundTruthInterpolator* ground_truth = nullptr);

  /// Reserves room for the records of `imu_samples` samples (optional).
  void Reserve(size_t imu_samples);
  void PushImu(const ImuSample& sample);
  void PushVo(const io::VoMeasurement& row);
  /// Processes everything still held; VO rows after the last IMU sample are counted as no_imu.
  void Finish();

  const EkfRunResult& Result() const { return result_; }
  EkfRunResult TakeResult() { return std::move(result_); }
  const NavigationFilter& Filter() const { return *filter_; }

 private:
  void Drain(int64_t up_to_ns);
  void ProcessImu(const ImuSample& sample);
  // The zero-velocity update of the static start at the filter's current sample, if it is one.
  void ApplyStaticStart(const ImuSample& sample);
  // Ends the static start early (the filter contradicts it) and re-opens the velocity and
  // accelerometer-bias sigma.
  void AbandonStaticStart(int64_t last_static_ns, const std::string& why);
  // The pending rows at exactly the filter's time (no propagation needed).
  void HandlePendingAtCurrentTime();
  void HandleGroup(const std::vector<io::VoMeasurement>& rows, const ImuSample& sample_at_t);
  // kUsedForInit, kRejectedInvalid, or kRejectedGate when the static start's tilt check refuses
  // the row (`nis` gets that check's statistic, NaN when not computed).
  VoStatus InitializeFromVo(const io::VoMeasurement& row, const ImuSample& sample_at_t,
                            double* nis);
  bool InitializeFromGroundTruth(const ImuSample& sample);
  void Record(const VoUpdateResult& result);
  void EmitStateRecord();
  void Warn(const std::string& message);
  std::vector<io::VoMeasurement> PopPendingAt(int64_t t_ns);

  io::SensorsConfig sensors_;
  EkfRunOptions options_;
  const metrics::GroundTruthInterpolator* ground_truth_;
  std::unique_ptr<NavigationFilter> filter_;
  ErrorStateEkf* ekf_ = nullptr;  // filter_ when it is the standard variant
  std::optional<StaticStartDetector> static_start_;
  int64_t gap_threshold_ns_ = 0;
  int64_t covariance_interval_ns_ = 0;

  std::deque<ImuSample> imu_queue_;  // received, not yet processed (latency window)
  std::multimap<int64_t, io::VoMeasurement> pending_vo_;
  bool have_newest_imu_ = false;
  int64_t newest_imu_ns_ = 0;
  bool have_prev_imu_ = false;
  ImuSample prev_imu_;  // the latest processed sample
  bool record_pending_ = false;
  bool have_cov_record_ = false;
  int64_t last_cov_record_ns_ = 0;
  int consecutive_rejections_ = 0;
  // A re-initialisation after consecutive rejections takes a row only if its attitude agrees,
  // through the gyro, with another recently rejected row: a run of rejections can end in a gross
  // outlier (after an IMU gap, say), and starting from it costs another run of rejections.
  struct RejectedRow {
    int64_t t_ns = 0;
    Eigen::Matrix3d R_T_I;
    double rotation_variance = 0.0;  // rad^2 per axis
    Eigen::Matrix3d R_gyro;          // R_gyro_ at the row
  };
  Eigen::Matrix3d GyroAttitudeAt(const ImuSample& at) const;  // R_gyro_ advanced to `at`
  bool AgreesWithARecentRejection(const io::VoMeasurement& row,
                                  const Eigen::Matrix3d& R_gyro) const;
  void PruneRejections(int64_t now_ns);
  void RememberRejection(const io::VoMeasurement& row, const Eigen::Matrix3d& R_gyro);
  std::deque<RejectedRow> recent_rejections_;
  // Raw gyro integrated (no bias) while recent_rejections_ is not empty, from any start.
  Eigen::Matrix3d R_gyro_ = Eigen::Matrix3d::Identity();
  int gyro_steps_ = 0;
  double tilt_gate_threshold_ = 0.0;  // chi-square(2) quantile of the gate probability
  // The VO confirmation of the static start: a reference row, then a later one that agrees.
  void ConfirmStaticStart(const io::VoMeasurement& row);
  bool static_confirmed_ = false;
  int confirm_failures_ = 0;
  bool have_rest_reference_ = false;
  int64_t rest_reference_ns_ = 0;
  Eigen::Vector3d rest_reference_p_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d rest_reference_cov_ = Eigen::Matrix3d::Zero();
  double confirm_threshold_ = 0.0;  // chi-square(3) quantile of the gate probability
  EkfRunResult result_;
};

/// The offline run over a dataset. EkfInputError when the IMU stream is empty, when --init vo
/// finds no VO row it can initialise from, or --init groundtruth has no ground truth covering the
/// IMU stream.
EkfRunResult RunEkf(const io::AslDataset& dataset, const EkfRunOptions& options);

/// A run the VO does not fit (more than half of >= 10 rows rejected by the gate, or more than 3
/// initialisations), or one stream it does not fit (more than half of its >= 10 rows), is not a
/// result to trust: the text of a warning naming the usual causes, else "". The simulator's
/// scenarios reject at most ~15% (washout) and initialise once or twice.
std::string PoorFitWarning(const EkfRunCounts& counts);

/// Ground-truth metrics of a run (ATE on the per-sample poses, NEES on the covariance records).
metrics::EkfMetrics EvaluateRun(const EkfRunResult& run,
                                const metrics::GroundTruthInterpolator& ground_truth);

/// Column header of sigma.csv for an error dimension of 15 or 9.
std::string SigmaCsvHeader(int error_dim);

/// Writes OUT/trajectory.tum, OUT/sigma.csv, OUT/updates.csv and, when `metrics` is given,
/// OUT/metrics.yaml (docs/ekf.md, "Outputs"). Every file is formatted and checked before the
/// first is written, and each is replaced atomically; io::OutputError otherwise. A run without
/// any sigma (every entry NaN: a smoother whose covariances failed) has no sigma.csv.
void WriteEkfOutputs(const std::filesystem::path& out_dir, const EkfRunResult& run,
                     const metrics::EkfMetrics* metrics);

}  // namespace dualspec::filter
