// The rendezvous dataset, ASL/EuRoC layout (docs/formats.md, "Rendezvous dataset"):
//
//   DS/sensors.yaml                          IMU noise, T_imu_cam and VO noise per camera, gravity
//   DS/imu0/data.csv                         IMU; DS/vo0, DS/vo1/data.csv: VO (any stream may be
//                                            missing or empty: a blinded or powered-down sensor)
//   DS/state_groundtruth_estimate0/data.csv  optional ground truth
//   DS/cam0/data.csv (+ data/<file>), cam1   optional image lists (listed files may be missing)
//
// Every reader checks each row (field count, strict numbers, NaN/inf, unit quaternions, strictly
// increasing timestamps) and throws InputError with file:line; nothing is dropped silently.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "estimation/models/geometry/se3.h"
#include "estimation/models/imu/imu_types.h"
#include "estimation/models/imu/preintegration.h"

namespace dualspec::io {

/// Cameras of the dataset: 0 visible (vo0, cam0), 1 thermal (vo1, cam1).
inline constexpr int kDatasetCameras = 2;

/// Plausibility limits of the readers: far beyond any real sensor, so a value past them is a
/// unit or typing error (which would otherwise overflow the estimators' arithmetic).
inline constexpr double kMinImuRateHz = 1.0;
inline constexpr double kMaxImuRateHz = 1e5;
inline constexpr double kMaxImuRate = 100.0;            ///< rad/s per axis
inline constexpr double kMaxImuSpecificForce = 2000.0;  ///< m/s^2 per axis (~200 g)
inline constexpr double kMaxGravity = 100.0;            ///< m/s^2
inline constexpr double kMaxVelocity = 1e5;             ///< ground-truth velocity per axis, m/s
/// IMU to camera (T_imu_cam translation), m: a rig on one vehicle; a value in mm is 1000x this.
inline constexpr double kMaxImuCameraDistance = 10.0;
/// VO sigmas (sensors.yaml): the position sigma at 1 m (m) and the rotation sigma (rad) at least
/// this, the position terms at most kMaxVoSigmaPosition (m, m/m) and the rotation at most pi.
inline constexpr double kMinVoSigma = 1e-9;
inline constexpr double kMaxVoSigmaPosition = 1e3;

/// One VO output: the pose of camera C in the target frame, T_T_C, measured at t_ns.
struct VoMeasurement {
  int64_t t_ns = 0;
  SE3d T_T_C;
  int camera = 0;  ///< stream index: 0 = vo0 (visible), 1 = vo1 (thermal)
};

/// One ground-truth row: pose and velocity of I in T, gyro and accelerometer biases.
struct GroundTruthState {
  int64_t t_ns = 0;
  SE3d T_T_I;
  Eigen::Vector3d v_T_I = Eigen::Vector3d::Zero();  ///< m/s, expressed in T
  Eigen::Vector3d b_g = Eigen::Vector3d::Zero();    ///< rad/s
  Eigen::Vector3d b_a = Eigen::Vector3d::Zero();    ///< m/s^2
};

/// A camN section of sensors.yaml.
struct CameraSensorConfig {
  std::string name;                          ///< e.g. "visible", "thermal"
  SE3d T_I_C;                                ///< T_imu_cam
  double vo_sigma_position_base = 0.0;       ///< m
  double vo_sigma_position_per_metre = 0.0;  ///< m per m of range to the target
  double vo_sigma_rotation = 0.0;            ///< rad

  /// Position sigma of a VO pose at `range_m` from the target (spec: base + per_metre * range).
  double VoSigmaPosition(double range_m) const {
    return vo_sigma_position_base + vo_sigma_position_per_metre * range_m;
  }
};

/// sensors.yaml.
struct SensorsConfig {
  ImuNoiseParams imu;
  /// cam0, cam1; a section may be absent when its VO stream is missing or empty.
  std::array<std::optional<CameraSensorConfig>, kDatasetCameras> cams;
  Eigen::Vector3d gravity_T = Eigen::Vector3d::Zero();  ///< m/s^2 in T ([0,0,0] in free fall)

  /// The IMU's noise and gravity as the shared preintegration and the filters take them.
  PreintegrationParams Preintegration() const {
    PreintegrationParams p;
    p.noise = imu;
    p.gravity_T = gravity_T;
    return p;
  }
};

/// One row of camN/data.csv: the image camN/data/<filename> taken at t_ns.
struct ImageEntry {
  int64_t t_ns = 0;
  std::string filename;
  /// The file exists (readers: a listed image may be missing, e.g. a copy of a dataset without
  /// its images; nothing in estimation reads them, so that is a warning, not an error).
  bool present = true;
};

struct AslDataset {
  SensorsConfig sensors;
  std::vector<ImuSample> imu;
  std::array<std::vector<VoMeasurement>, kDatasetCameras> vo;   ///< empty = blinded sensor
  std::optional<std::vector<GroundTruthState>> ground_truth;    ///< absent in real data
  std::array<std::vector<ImageEntry>, kDatasetCameras> images;  ///< empty = no images
};

/// Reads the dataset in `dir`. InputError when dir or sensors.yaml is missing, when there is no
/// stream at all, when any file is malformed (file:line or key) or when a VO stream has rows but
/// sensors.yaml has no section for its camera. Listed images that do not exist are kept with
/// ImageEntry::present false and warned about once per camera.
AslDataset ReadAslDataset(const std::filesystem::path& dir);

/// Writes sensors.yaml and every stream: imu0 always, voN when it has rows or sensors.yaml has
/// camN (header only when empty), ground truth when present, camN/data.csv when there are
/// images (the image files themselves are the caller's). Everything is formatted and checked
/// before the first file is written, and each file is replaced atomically; OutputError otherwise.
void WriteAslDataset(const std::filesystem::path& dir, const AslDataset& dataset);

// The single files, for tools that produce or consume one stream.
SensorsConfig ReadSensorsConfig(const std::filesystem::path& file);
void WriteSensorsConfig(const std::filesystem::path& file, const SensorsConfig& sensors);
std::vector<ImuSample> ReadImuCsv(const std::filesystem::path& file);
void WriteImuCsv(const std::filesystem::path& file, const std::vector<ImuSample>& imu);
/// `camera` is stored in each measurement (0 for vo0, 1 for vo1).
std::vector<VoMeasurement> ReadVoCsv(const std::filesystem::path& file, int camera);
void WriteVoCsv(const std::filesystem::path& file, const std::vector<VoMeasurement>& vo);
std::vector<GroundTruthState> ReadGroundTruthCsv(const std::filesystem::path& file);
void WriteGroundTruthCsv(const std::filesystem::path& file,
                         const std::vector<GroundTruthState>& states);
/// camN/data.csv; each filename must be relative and exist in the data/ folder beside the file.
std::vector<ImageEntry> ReadImageList(const std::filesystem::path& file);
void WriteImageList(const std::filesystem::path& file, const std::vector<ImageEntry>& images);

/// dir/camN/data/<filename>.
std::filesystem::path ImagePath(const std::filesystem::path& dir, int camera,
                                const ImageEntry& image);

/// How far imu0's median sample interval may be from 1 / update_rate before update_rate is taken
/// for wrong: 5% of the rate is 2.5% of the per-sample noise sigma, well inside what noise
/// figures are known to (they are commonly inflated x2 to x10), and clock or timestamping
/// differences stay far below it.
inline constexpr double kImuRateTolerance = 0.05;

/// imu0's sample period from its timestamps against sensors.yaml's update_rate (docs/formats.md,
/// "IMU rate").
struct ImuRateCheck {
  double update_rate_hz = 0.0;     ///< sensors.yaml imu0.update_rate
  int64_t median_interval_ns = 0;  ///< median interval of imu0; 0 with fewer than 2 samples
  double measured_rate_hz = 0.0;   ///< 1e9 / median_interval_ns; 0 with fewer than 2 samples
  /// The median interval differs from 1 / update_rate by more than kImuRateTolerance of it.
  bool mismatch = false;

  /// For a mismatch: both values, that the estimators use the measured one and what to fix
  /// ("" otherwise). `sensors_yaml` names the file in the message.
  std::string Warning(const std::string& sensors_yaml) const;
};

/// Compares imu0's median interval with sensors.imu.update_rate_hz.
ImuRateCheck CheckImuRate(const AslDataset& dataset);

/// The accelerometer against sensors.yaml's gravity_T, before estimate, compare or validate
/// trust either: at every VO row the IMU sample nearest in time (within 50 ms) is rotated into T
/// by the VO attitude (R_T_C R_I_Cᵀ), and the component-wise median of those specific forces must
/// be within kMaxGravityMismatch of -gravity_T (a vehicle's acceleration, at the median, is far
/// smaller; gross VO outliers are outvoted). Throws InputError naming `sensors_yaml` when it is
/// not (a flipped sign, gravity missing or given in free fall, a wrong T_imu_cam rotation).
/// Silent with fewer than kMinGravityCheckRows rows or less than 10 s between the first and last.
inline constexpr double kMaxGravityMismatch = 4.9;  ///< m/s^2: half of g
inline constexpr int kMinGravityCheckRows = 10;
void CheckGravityAgainstImu(const AslDataset& dataset, const std::filesystem::path& sensors_yaml);

/// The ground truth's attitude against the gyro, before its ATE and NEES are trusted: over
/// consecutive windows of kGroundTruthCheckWindowNs, the rate of the ground truth's rotation
/// R_T_Iᵀ(t) R_T_I(t + w) against the gyro's integral over the window. With a constant bias
/// removed (the component-wise median), a median difference above kMaxGroundTruthRateMismatch and
/// above half the gyro's median rate (a quaternion order swapped, a ground truth of another body
/// frame, another clock) gives the text of a warning; else "" (also with fewer than 10 windows).
/// 4 s windows keep mocap noise (0.3 deg a sample: 0.002 rad/s) and bias drift far below it.
inline constexpr int64_t kGroundTruthCheckWindowNs = 4'000'000'000;
inline constexpr double kMaxGroundTruthRateMismatch = 0.01;  ///< rad/s
std::string GroundTruthRotationWarning(const AslDataset& dataset);

/// What makes `estimate` refuse a dataset that reads well (for `validate`): no IMU row, or fewer
/// than the smoothers need (3), no VO row (only --init groundtruth can start the filter), no VO
/// row within the IMU's time span (--init vo cannot start: clocks of another origin?). One
/// sentence each; empty when none applies.
std::vector<std::string> EstimateReadinessWarnings(const AslDataset& dataset);

/// What estimate and compare do before they run: on a mismatch, sensors.imu.update_rate_hz
/// becomes the measured rate, so that the noise of a sample is discretised with the interval the
/// IMU really sampled at (and gaps are judged against it). Within the tolerance the file's value
/// stays, bit for bit. Returns the check (its Warning() is for the user).
ImuRateCheck UseMeasuredImuRate(AslDataset* dataset);

/// A dataset as estimate and compare run on it: ReadAslDataset, CheckGravityAgainstImu (both throw
/// InputError), then the ground-truth attitude check and UseMeasuredImuRate, whose warnings (the
/// user's to read) are appended to `warnings`.
AslDataset ReadAslDatasetForEstimation(const std::filesystem::path& dir,
                                       std::vector<std::string>* warnings);

/// Per-stream figures for `dualspec validate`.
struct StreamSummary {
  std::string name;  ///< "imu0", "vo0", "vo1", "state_groundtruth_estimate0", "cam0", "cam1"
  size_t count = 0;
  int64_t first_ns = 0;
  int64_t last_ns = 0;
  double mean_rate_hz = 0.0;  ///< (count - 1) / duration; 0 below two rows
  int64_t max_gap_ns = 0;     ///< largest interval between consecutive rows
  size_t missing_files = 0;   ///< image lists: listed files that do not exist
  std::string first_missing;  ///< the first of them
};

/// imu0, vo0, vo1 always; ground truth and image lists when present.
std::vector<StreamSummary> SummarizeAslDataset(const AslDataset& dataset);
/// One line, e.g. "imu0: 12001 rows, 1403636579.000000000 s to 1403636639.000000000 s (60.000 s),
/// mean 200.00 Hz, largest gap 0.005 s"; "vo1: empty".
std::string FormatStreamSummary(const StreamSummary& summary);

}  // namespace dualspec::io
