#include "estimation/io/asl_dataset.h"

#include <glog/logging.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <utility>

#include "estimation/io/csv.h"
#include "estimation/io/csv_geometry.h"
#include "estimation/io/error.h"
#include "estimation/io/numbers.h"
#include "estimation/io/yaml_util.h"
#include "estimation/models/geometry/angles.h"
#include "estimation/models/geometry/so3.h"

namespace dualspec::io {
namespace {

// Header lines exactly as in the spec; the column names for messages are cut from them, so that
// the layout is written down once.
constexpr char kImuHeader[] =
    "#timestamp [ns],w_RS_S_x,w_RS_S_y,w_RS_S_z [rad s^-1],a_RS_S_x,a_RS_S_y,a_RS_S_z [m s^-2]";
constexpr char kVoHeader[] = "#timestamp [ns],p_TC_x,p_TC_y,p_TC_z [m],q_TC_w,q_TC_x,q_TC_y,q_TC_z";
constexpr char kGroundTruthHeader[] =
    "#timestamp,p_x,p_y,p_z,q_w,q_x,q_y,q_z,v_x,v_y,v_z,bw_x,bw_y,bw_z,ba_x,ba_y,ba_z";
constexpr char kImageHeader[] = "#timestamp [ns],filename";

constexpr char kGroundTruthFolder[] = "state_groundtruth_estimate0";

std::vector<std::string> ColumnNames(const char* header) {
  std::vector<std::string> names;
  std::string name;
  for (const char* c = header + 1; *c; ++c) {
    if (*c == ',') {
      names.push_back(name);
      name.clear();
    } else {
      name += *c;
    }
  }
  names.push_back(name);
  return names;
}

CsvReader OpenTable(const std::filesystem::path& file, const char* header) {
  return CsvReader(file, ColumnNames(header), std::string("'") + (header + 1) + "'");
}

/// A unit or typing error (1e300 would overflow the estimators' arithmetic): the row is refused.
std::filesystem::path StreamFile(const std::filesystem::path& dir, const std::string& stream) {
  return dir / stream / "data.csv";
}

std::string CameraKey(int camera) { return "cam" + std::to_string(camera); }
std::string VoKey(int camera) { return "vo" + std::to_string(camera); }

// ---- sensors.yaml -------------------------------------------------------------------------

double NonNegative(const YamlNode& node) {
  const double value = node.AsDouble();
  if (value < 0.0)
    node.Fail("must not be negative (got " + FormatDouble(value) + ")",
              "write a standard deviation or density >= 0");
  return value;
}

double Positive(const YamlNode& node, const std::string& what_to_do) {
  const double value = node.AsDouble();
  if (!(value > 0.0)) node.Fail("must be positive (got " + FormatDouble(value) + ")", what_to_do);
  return value;
}

/// `value` of `node` at most `limit` (a bound far beyond any real sensor: a larger value is a
/// unit or typing error that would overflow the estimators' arithmetic).
double AtMost(const YamlNode& node, double value, double limit, const std::string& unit) {
  if (value > limit)
    node.Fail(FormatDouble(value) + " " + unit + " is beyond any real IMU (at most " +
                  FormatDouble(limit) + ")",
              "check the value and its unit (Kalibr's imu.yaml units)");
  return value;
}

ImuNoiseParams ReadImuNoise(const YamlNode& imu) {
  ImuNoiseParams noise;
  const YamlNode rate = imu.Get("update_rate", "add update_rate: <IMU rate in Hz>");
  noise.update_rate_hz = Positive(rate, "write the rate in Hz");
  if (noise.update_rate_hz < kMinImuRateHz || noise.update_rate_hz > kMaxImuRateHz)
    rate.Fail("update_rate " + FormatDouble(noise.update_rate_hz) + " Hz is outside [" +
                  FormatDouble(kMinImuRateHz) + ", " + FormatDouble(kMaxImuRateHz) + "]",
              "write the IMU's sample rate in Hz");
  const auto figure = [&imu](const char* key, const char* unit, double limit) {
    const YamlNode node = imu.Get(key, std::string("add ") + key + ": <" + unit + ">");
    const double value = AtMost(node, NonNegative(node), limit, unit);
    if (value > 0.0 && value < ImuNoiseParams::kMinNonZeroFigure)  // see kMinNonZeroFigure
      node.Fail(FormatDouble(value) + " " + unit + " is below any real IMU (at least " +
                    FormatDouble(ImuNoiseParams::kMinNonZeroFigure) + ", or 0 for an ideal sensor)",
                "check the value and its unit (Kalibr's imu.yaml units)");
    return value;
  };
  noise.gyroscope_noise_density = figure("gyroscope_noise_density", "rad/s/sqrt(Hz)", 1.0);
  noise.gyroscope_random_walk = figure("gyroscope_random_walk", "rad/s^2/sqrt(Hz)", 1.0);
  noise.accelerometer_noise_density = figure("accelerometer_noise_density", "m/s^2/sqrt(Hz)", 10.0);
  noise.accelerometer_random_walk = figure("accelerometer_random_walk", "m/s^3/sqrt(Hz)", 10.0);
  return noise;
}

// The VO sigmas' bounds, one rule for the reader and the writer: far outside any VO, so that a
// typing or unit error is named at its line rather than as an overflow in the filter's output
// (the position sigma at 1 m between 1 nm and 1 km, the rotation between 1 nrad and pi).
bool VoPositionSigmaInRange(double base, double per_metre) {
  return base + per_metre >= kMinVoSigma && base <= kMaxVoSigmaPosition &&
         per_metre <= kMaxVoSigmaPosition;
}
bool VoRotationSigmaInRange(double sigma) { return sigma >= kMinVoSigma && sigma <= kPi; }

CameraSensorConfig ReadCameraSensor(const YamlNode& cam) {
  CameraSensorConfig config;
  config.name = cam.Get("name", "add name: visible (cam0) or thermal (cam1)").AsString();
  const YamlNode T_imu_cam =
      cam.Get("T_imu_cam", "add T_imu_cam: the 4x4 transform T_I_C as a list of 4 rows");
  config.T_I_C = T_imu_cam.AsTransform();
  if (const double distance = config.T_I_C.translation().stableNorm();
      distance > kMaxImuCameraDistance)
    T_imu_cam.Fail("the camera is " + FormatFixed(distance, 3) +
                       " m from the IMU; a rig's is at most " +
                       FormatDouble(kMaxImuCameraDistance) + " m",
                   "write the translation in metres (not millimetres)");
  const YamlNode position =
      cam.Get("vo_sigma_position", "add vo_sigma_position: [base, per_metre] in m and m/m");
  const std::vector<double> sigma = position.AsDoubles();
  if (sigma.size() != 2) {
    position.Fail("expected 2 values [base, per_metre], found " + std::to_string(sigma.size()),
                  "write vo_sigma_position: [base, per_metre] (sigma = base + per_metre * range)");
  }
  if (!(sigma[0] >= 0.0 && sigma[1] >= 0.0 && sigma[0] + sigma[1] > 0.0)) {
    position.Fail("base and per_metre must be >= 0 and not both 0",
                  "write vo_sigma_position: [base, per_metre] (sigma = base + per_metre * range)");
  }
  if (!VoPositionSigmaInRange(sigma[0], sigma[1])) {
    position.Fail("[" + FormatDouble(sigma[0]) + ", " + FormatDouble(sigma[1]) +
                      "] is outside any VO's range (base + per_metre between " +
                      FormatDouble(kMinVoSigma) + " and " + FormatDouble(kMaxVoSigmaPosition) +
                      " m at 1 m)",
                  "write vo_sigma_position in metres: [base, per_metre], e.g. [0.005, 0.01]");
  }
  config.vo_sigma_position_base = sigma[0];
  config.vo_sigma_position_per_metre = sigma[1];
  const YamlNode rotation = cam.Get("vo_sigma_rotation", "add vo_sigma_rotation: <rad>");
  config.vo_sigma_rotation = Positive(rotation, "write the VO rotation standard deviation in rad");
  if (!VoRotationSigmaInRange(config.vo_sigma_rotation))
    rotation.Fail(FormatDouble(config.vo_sigma_rotation) + " rad is outside [" +
                      FormatDouble(kMinVoSigma) + ", pi]",
                  "write the VO rotation standard deviation in radians (not degrees)");
  return config;
}

YamlWriter FormatSensors(const std::filesystem::path& file, const SensorsConfig& sensors) {
  // The reader's rules, checked before writing (ReadImuNoise, ReadCameraSensor).
  const auto refuse = [&file](const std::string& problem) {
    throw OutputError(file, 0, "refusing to write " + problem,
                      "fix the sensor configuration passed to the writer");
  };
  const ImuNoiseParams& imu = sensors.imu;
  if (const std::string problem = imu.Validate(); !problem.empty()) refuse("imu0: " + problem);
  for (int c = 0; c < kDatasetCameras; ++c) {
    if (!sensors.cams[c]) continue;
    const CameraSensorConfig& cam = *sensors.cams[c];
    const double base = cam.vo_sigma_position_base, per_metre = cam.vo_sigma_position_per_metre;
    if (cam.name.empty()) refuse(CameraKey(c) + ": an empty name");
    if (!(base >= 0.0 && per_metre >= 0.0 && base + per_metre > 0.0))
      refuse(CameraKey(c) + ": vo_sigma_position must be >= 0 and not both 0");
    if (!VoPositionSigmaInRange(base, per_metre))
      refuse(CameraKey(c) + ": vo_sigma_position outside the reader's range");
    if (!VoRotationSigmaInRange(cam.vo_sigma_rotation))
      refuse(CameraKey(c) + ": vo_sigma_rotation outside [" + FormatDouble(kMinVoSigma) +
             ", pi] rad");
    if (cam.T_I_C.translation().stableNorm() > kMaxImuCameraDistance)
      refuse(CameraKey(c) + ": T_imu_cam more than " + FormatDouble(kMaxImuCameraDistance) +
             " m from the IMU");
  }

  YamlWriter yaml(file);
  yaml.Comment("Rendezvous dataset sensors (docs/formats.md). Kalibr noise names and units.");
  yaml.Key(0, "imu0")
      .Number(1, "update_rate", imu.update_rate_hz)
      .Number(1, "gyroscope_noise_density", imu.gyroscope_noise_density)
      .Number(1, "gyroscope_random_walk", imu.gyroscope_random_walk)
      .Number(1, "accelerometer_noise_density", imu.accelerometer_noise_density)
      .Number(1, "accelerometer_random_walk", imu.accelerometer_random_walk);
  for (int c = 0; c < kDatasetCameras; ++c) {
    if (!sensors.cams[c]) continue;
    const CameraSensorConfig& cam = *sensors.cams[c];
    yaml.Key(0, CameraKey(c))
        .String(1, "name", cam.name)
        .Matrix(1, "T_imu_cam", cam.T_I_C.Matrix())
        .Numbers(1, "vo_sigma_position",
                 {cam.vo_sigma_position_base, cam.vo_sigma_position_per_metre})
        .Number(1, "vo_sigma_rotation", cam.vo_sigma_rotation);
  }
  const Eigen::Vector3d& g = sensors.gravity_T;
  yaml.Numbers(0, "gravity_T", {g.x(), g.y(), g.z()});
  return yaml;
}

// ---- CSV streams --------------------------------------------------------------------------

CsvWriter FormatImu(const std::filesystem::path& file, const std::vector<ImuSample>& imu) {
  CsvWriter csv(file, kImuHeader);
  for (const ImuSample& sample : imu) {
    csv.Timestamp(sample.t_ns);
    WriteVector3(csv, sample.gyro);
    WriteVector3(csv, sample.accel);
    csv.EndRow();
  }
  return csv;
}

CsvWriter FormatVo(const std::filesystem::path& file, const std::vector<VoMeasurement>& vo) {
  CsvWriter csv(file, kVoHeader);
  for (const VoMeasurement& m : vo) {
    csv.Timestamp(m.t_ns);
    WriteVector3(csv, m.T_T_C.translation());
    WriteQuaternionWxyz(csv, m.T_T_C.rotation());
    csv.EndRow();
  }
  return csv;
}

CsvWriter FormatGroundTruth(const std::filesystem::path& file,
                            const std::vector<GroundTruthState>& states) {
  CsvWriter csv(file, kGroundTruthHeader);
  for (const GroundTruthState& s : states) {
    csv.Timestamp(s.t_ns);
    WriteVector3(csv, s.T_T_I.translation());
    WriteQuaternionWxyz(csv, s.T_T_I.rotation());
    WriteVector3(csv, s.v_T_I);
    WriteVector3(csv, s.b_g);
    WriteVector3(csv, s.b_a);
    csv.EndRow();
  }
  return csv;
}

CsvWriter FormatImages(const std::filesystem::path& file, const std::vector<ImageEntry>& images) {
  CsvWriter csv(file, kImageHeader);
  for (const ImageEntry& image : images) {
    csv.Timestamp(image.t_ns).Text(image.filename);
    csv.EndRow();
  }
  return csv;
}

StreamSummary Summarize(const std::string& name, const std::vector<int64_t>& t_ns) {
  StreamSummary summary;
  summary.name = name;
  summary.count = t_ns.size();
  if (t_ns.empty()) return summary;
  summary.first_ns = t_ns.front();
  summary.last_ns = t_ns.back();
  for (size_t i = 1; i < t_ns.size(); ++i)
    summary.max_gap_ns = std::max(summary.max_gap_ns, t_ns[i] - t_ns[i - 1]);
  if (t_ns.size() >= 2 && summary.last_ns > summary.first_ns) {
    summary.mean_rate_hz = static_cast<double>(t_ns.size() - 1) /
                           (static_cast<double>(summary.last_ns - summary.first_ns) * 1e-9);
  }
  return summary;
}

template <typename Row>
std::vector<int64_t> Times(const std::vector<Row>& rows) {
  std::vector<int64_t> t_ns;
  t_ns.reserve(rows.size());
  for (const Row& row : rows) t_ns.push_back(row.t_ns);
  return t_ns;
}

StreamSummary SummarizeImages(const std::string& name, const std::vector<ImageEntry>& images) {
  StreamSummary summary = Summarize(name, Times(images));
  for (const ImageEntry& image : images) {
    if (image.present) continue;
    if (summary.missing_files++ == 0) summary.first_missing = image.filename;
  }
  return summary;
}

}  // namespace

// ---- single files ---------------------------------------------------------------------------

SensorsConfig ReadSensorsConfig(const std::filesystem::path& file) {
  const YamlNode root = YamlNode::LoadFile(file);
  SensorsConfig sensors;
  sensors.imu = ReadImuNoise(
      root.Get("imu0", "add an imu0 section with update_rate and the four Kalibr noise figures"));
  for (int c = 0; c < kDatasetCameras; ++c) {
    if (const std::optional<YamlNode> cam = root.Find(CameraKey(c)))
      sensors.cams[c] = ReadCameraSensor(*cam);
  }
  const YamlNode gravity = root.Get("gravity_T",
                                    "add gravity_T: [gx, gy, gz] in m/s^2 in the target frame "
                                    "([0, 0, 0] in free fall)");
  const std::vector<double> g = gravity.AsDoubles(3);
  sensors.gravity_T = Eigen::Vector3d(g[0], g[1], g[2]);
  if (sensors.gravity_T.stableNorm() > kMaxGravity)
    gravity.Fail("|gravity_T| = " + FormatDouble(sensors.gravity_T.stableNorm()) +
                     " m/s^2 is not a gravity (at most " + FormatDouble(kMaxGravity) + ")",
                 "write gravity in the target frame in m/s^2 (about 9.81 on Earth)");
  return sensors;
}

void WriteSensorsConfig(const std::filesystem::path& file, const SensorsConfig& sensors) {
  FormatSensors(file, sensors).Commit();
}

namespace {

/// The upper median of a non-empty list (the checks below vote with it: outliers do not move it).
template <class T>
T Median(std::vector<T> values) {
  std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
  return values[values.size() / 2];
}

// The median, not the mean: dropouts and jitter do not move it. 0 with fewer than 2 samples.
int64_t MedianImuIntervalNs(const std::vector<ImuSample>& imu) {
  if (imu.size() < 2) return 0;
  std::vector<int64_t> intervals(imu.size() - 1);
  for (size_t k = 1; k < imu.size(); ++k) intervals[k - 1] = imu[k].t_ns - imu[k - 1].t_ns;
  return Median(std::move(intervals));
}

// Timestamps in another unit (µs, ms, s) pass every per-row check and make the IMU look like
// 200 kHz or 0.2 mHz; the median interval tells, before the estimators make nonsense of it.
void RefuseImplausibleImuInterval(const std::filesystem::path& file,
                                  const std::vector<ImuSample>& imu) {
  if (imu.size() < 3) return;
  const double median_ns = static_cast<double>(MedianImuIntervalNs(imu));
  const double rate_hz = 1e9 / median_ns;
  if (rate_hz >= kMinImuRateHz && rate_hz <= kMaxImuRateHz) return;
  std::string guess;
  const std::pair<double, const char*> units[] = {
      {1e3, "microseconds"}, {1e6, "milliseconds"}, {1e9, "seconds"}};
  for (const auto& [factor, unit] : units) {
    const double scaled_hz = rate_hz / factor;
    if (rate_hz > kMaxImuRateHz && scaled_hz >= 10.0 && scaled_hz <= 2000.0) {
      guess =
          "; read as " + std::string(unit) + " they would be " + FormatFixed(scaled_hz, 1) + " Hz";
      break;
    }
  }
  throw InputError(file, 0,
                   "the median interval between IMU samples is " + FormatDouble(median_ns) +
                       " ns (" + FormatFixed(rate_hz, rate_hz >= 1.0 ? 0 : 6) +
                       " Hz, where any IMU has " + FormatDouble(kMinImuRateHz) + " Hz to " +
                       FormatDouble(kMaxImuRateHz / 1e3) +
                       " kHz): the timestamps are not in nanoseconds" + guess,
                   "write the timestamps as int64 nanoseconds (docs/formats.md)");
}

}  // namespace

std::vector<ImuSample> ReadImuCsv(const std::filesystem::path& file) {
  CsvReader reader = OpenTable(file, kImuHeader);
  std::vector<ImuSample> imu;
  IncreasingTimestamps order;
  while (reader.Next()) {
    const CsvRow& row = reader.row();
    ImuSample sample;
    sample.t_ns = row.Int64(0);
    order.Check(row, sample.t_ns);
    sample.gyro = ReadVector3(row, 1);
    sample.accel = ReadVector3(row, 4);
    RefuseBeyond(row, 1, sample.gyro, kMaxImuRate, "rad/s", "any gyroscope's range", "|w|");
    RefuseBeyond(row, 4, sample.accel, kMaxImuSpecificForce, "m/s^2", "any accelerometer's range",
                 "|a|");
    imu.push_back(sample);
  }
  RefuseImplausibleImuInterval(file, imu);
  return imu;
}

void WriteImuCsv(const std::filesystem::path& file, const std::vector<ImuSample>& imu) {
  FormatImu(file, imu).Commit();
}

std::vector<VoMeasurement> ReadVoCsv(const std::filesystem::path& file, int camera) {
  CsvReader reader = OpenTable(file, kVoHeader);
  std::vector<VoMeasurement> vo;
  IncreasingTimestamps order;
  while (reader.Next()) {
    const CsvRow& row = reader.row();
    VoMeasurement m;
    m.t_ns = row.Int64(0);
    order.Check(row, m.t_ns);
    const Eigen::Vector3d p = ReadVector3(row, 1);
    RefuseBeyond(row, 1, p, kMaxPosition, "m", "any relative navigation", "|p|");
    m.T_T_C = SE3d(ReadQuaternionWxyz(row, 4), p);
    m.camera = camera;
    vo.push_back(m);
  }
  return vo;
}

void WriteVoCsv(const std::filesystem::path& file, const std::vector<VoMeasurement>& vo) {
  FormatVo(file, vo).Commit();
}

std::vector<GroundTruthState> ReadGroundTruthCsv(const std::filesystem::path& file) {
  CsvReader reader = OpenTable(file, kGroundTruthHeader);
  std::vector<GroundTruthState> states;
  IncreasingTimestamps order;
  while (reader.Next()) {
    const CsvRow& row = reader.row();
    GroundTruthState s;
    s.t_ns = row.Int64(0);
    order.Check(row, s.t_ns);
    const Eigen::Vector3d p = ReadVector3(row, 1);
    RefuseBeyond(row, 1, p, kMaxPosition, "m", "any relative navigation", "|p|");
    s.T_T_I = SE3d(ReadQuaternionWxyz(row, 4), p);
    s.v_T_I = ReadVector3(row, 8);
    RefuseBeyond(row, 8, s.v_T_I, kMaxVelocity, "m/s", "any relative navigation", "|v|");
    s.b_g = ReadVector3(row, 11);
    RefuseBeyond(row, 11, s.b_g, kMaxImuRate, "rad/s", "any gyroscope's range", "|b_g|");
    s.b_a = ReadVector3(row, 14);
    RefuseBeyond(row, 14, s.b_a, kMaxImuSpecificForce, "m/s^2", "any accelerometer's range",
                 "|b_a|");
    states.push_back(s);
  }
  return states;
}

void WriteGroundTruthCsv(const std::filesystem::path& file,
                         const std::vector<GroundTruthState>& states) {
  FormatGroundTruth(file, states).Commit();
}

std::vector<ImageEntry> ReadImageList(const std::filesystem::path& file) {
  CsvReader reader = OpenTable(file, kImageHeader);
  const std::filesystem::path data_dir = file.parent_path() / "data";
  std::vector<ImageEntry> images;
  IncreasingTimestamps order;
  while (reader.Next()) {
    const CsvRow& row = reader.row();
    ImageEntry image;
    image.t_ns = row.Int64(0);
    order.Check(row, image.t_ns);
    image.filename = row.Text(1);
    const std::filesystem::path relative(image.filename);
    const bool escapes = relative.is_absolute() ||
                         std::any_of(relative.begin(), relative.end(),
                                     [](const std::filesystem::path& p) { return p == ".."; });
    if (escapes) {
      row.Fail(row.DescribeColumn(1) + ": '" + image.filename + "' is not inside data/",
               "give the file name relative to the data/ folder beside data.csv");
    }
    std::error_code ec;
    image.present = std::filesystem::is_regular_file(data_dir / relative, ec);
    images.push_back(image);
  }
  return images;
}

void WriteImageList(const std::filesystem::path& file, const std::vector<ImageEntry>& images) {
  FormatImages(file, images).Commit();
}

std::filesystem::path ImagePath(const std::filesystem::path& dir, int camera,
                                const ImageEntry& image) {
  return dir / CameraKey(camera) / "data" / image.filename;
}

// ---- whole dataset --------------------------------------------------------------------------

AslDataset ReadAslDataset(const std::filesystem::path& dir) {
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) {
    throw InputError(dir, 0, "dataset directory not found",
                     "give the top folder of an ASL/EuRoC dataset (the one holding sensors.yaml "
                     "and imu0/)");
  }
  AslDataset dataset;
  dataset.sensors = ReadSensorsConfig(dir / "sensors.yaml");
  // A file where a stream's folder belongs is a wrong layout, not a powered-down sensor.
  for (const std::string& stream : {std::string("imu0"), VoKey(0), VoKey(1), CameraKey(0),
                                    CameraKey(1), std::string(kGroundTruthFolder)}) {
    const std::filesystem::path folder = dir / stream;
    if (ExistsUnlessABrokenLink(folder) && !std::filesystem::is_directory(folder, ec)) {
      throw InputError(folder, 0, "is a file, not a folder",
                       "the stream's rows go in " + stream + "/data.csv (docs/formats.md)");
    }
  }

  // Any stream may be missing (spec: a powered-down sensor), imu0 too; but a folder with
  // sensors.yaml and no stream at all is more likely a wrong path than a dataset.
  const std::filesystem::path imu_file = StreamFile(dir, "imu0");
  if (ExistsUnlessABrokenLink(imu_file)) {
    dataset.imu = ReadImuCsv(imu_file);
    if (dataset.imu.empty()) LOG(WARNING) << imu_file.string() << ": no IMU rows";
  } else {
    bool any_stream = false;
    for (int c = 0; c < kDatasetCameras; ++c)
      any_stream = any_stream || ExistsUnlessABrokenLink(StreamFile(dir, VoKey(c))) ||
                   ExistsUnlessABrokenLink(StreamFile(dir, CameraKey(c)));
    if (!any_stream) {
      throw InputError(imu_file, 0, "no stream found (neither imu0 nor vo0, vo1, cam0, cam1)",
                       std::string("an ASL dataset has imu0/data.csv with the header ") +
                           kImuHeader + "; check that the path is the dataset's top folder");
    }
    LOG(WARNING) << imu_file.string() << " not present: no IMU (estimate needs one)";
  }

  for (int c = 0; c < kDatasetCameras; ++c) {
    const std::filesystem::path vo_file = StreamFile(dir, VoKey(c));
    if (ExistsUnlessABrokenLink(vo_file)) {
      dataset.vo[c] = ReadVoCsv(vo_file, c);
    } else {
      VLOG(1) << vo_file.string() << " not present: " << VoKey(c) << " treated as blinded";
    }
    if (!dataset.vo[c].empty() && !dataset.sensors.cams[c]) {
      throw InputError(
          dir / "sensors.yaml", 0,
          VoKey(c) + "/data.csv has " + std::to_string(dataset.vo[c].size()) +
              " rows but there is no " + CameraKey(c) + " section",
          "add " + CameraKey(c) + " with name, T_imu_cam, vo_sigma_position and vo_sigma_rotation");
    }
    const std::filesystem::path image_file = StreamFile(dir, CameraKey(c));
    if (ExistsUnlessABrokenLink(image_file)) {
      dataset.images[c] = ReadImageList(image_file);
      const StreamSummary summary = SummarizeImages(CameraKey(c), dataset.images[c]);
      if (summary.missing_files > 0)
        LOG(WARNING) << image_file.string() << ": " << summary.missing_files << " of "
                     << summary.count << " listed images do not exist (first: "
                     << (image_file.parent_path() / "data" / summary.first_missing).string()
                     << "); estimate does not read them";
    }
  }

  const std::filesystem::path truth_file = StreamFile(dir, kGroundTruthFolder);
  if (ExistsUnlessABrokenLink(truth_file)) dataset.ground_truth = ReadGroundTruthCsv(truth_file);
  return dataset;
}

void WriteAslDataset(const std::filesystem::path& dir, const AslDataset& dataset) {
  // Format (and so check) everything first: a bad value must not leave half a dataset behind.
  std::vector<YamlWriter> yaml;
  std::vector<CsvWriter> csv;
  yaml.push_back(FormatSensors(dir / "sensors.yaml", dataset.sensors));
  csv.push_back(FormatImu(StreamFile(dir, "imu0"), dataset.imu));
  for (int c = 0; c < kDatasetCameras; ++c) {
    if (!dataset.vo[c].empty() && !dataset.sensors.cams[c]) {
      throw OutputError(dir / "sensors.yaml", 0,
                        "refusing to write " + VoKey(c) + " without a " + CameraKey(c) +
                            " section (the reader would reject the dataset)",
                        "set sensors.cams[" + std::to_string(c) + "]");
    }
    if (!dataset.vo[c].empty() || dataset.sensors.cams[c])
      csv.push_back(FormatVo(StreamFile(dir, VoKey(c)), dataset.vo[c]));
    if (!dataset.images[c].empty())
      csv.push_back(FormatImages(StreamFile(dir, CameraKey(c)), dataset.images[c]));
  }
  if (dataset.ground_truth)
    csv.push_back(FormatGroundTruth(StreamFile(dir, kGroundTruthFolder), *dataset.ground_truth));

  for (CsvWriter& writer : csv) writer.Commit();
  for (YamlWriter& writer : yaml) writer.Commit();
}

std::vector<std::string> EstimateReadinessWarnings(const AslDataset& dataset) {
  std::vector<std::string> warnings;
  const std::vector<ImuSample>& imu = dataset.imu;
  if (imu.empty()) {
    warnings.push_back("imu0 has no rows: estimate needs the IMU");
  } else if (imu.size() < 3) {
    warnings.push_back("imu0 has " + std::to_string(imu.size()) +
                       " rows: too few for estimate --mode window or batch (their states need two "
                       "IMU intervals between them)");
  }
  size_t rows = 0, inside = 0;
  for (const std::vector<VoMeasurement>& stream : dataset.vo) {
    rows += stream.size();
    if (imu.empty()) continue;
    for (const VoMeasurement& m : stream)
      inside += m.t_ns >= imu.front().t_ns && m.t_ns <= imu.back().t_ns;
  }
  if (rows == 0) {
    warnings.push_back(
        "no VO rows (vo0, vo1): estimate can start only from ground truth (--init groundtruth)");
  } else if (!imu.empty() && inside == 0) {
    warnings.push_back("none of the " + std::to_string(rows) +
                       " VO rows lies within imu0's time span (" +
                       FormatNanosecondsAsSeconds(imu.front().t_ns) + " s to " +
                       FormatNanosecondsAsSeconds(imu.back().t_ns) +
                       " s): estimate --init vo cannot start; are the streams stamped by one "
                       "clock?");
  }
  return warnings;
}

ImuRateCheck CheckImuRate(const AslDataset& dataset) {
  ImuRateCheck check;
  check.update_rate_hz = dataset.sensors.imu.update_rate_hz;
  const std::vector<ImuSample>& imu = dataset.imu;
  if (imu.size() < 2 || !(check.update_rate_hz > 0.0)) return check;
  check.median_interval_ns = MedianImuIntervalNs(imu);
  if (check.median_interval_ns <= 0) return check;
  check.measured_rate_hz = 1e9 / static_cast<double>(check.median_interval_ns);
  const double nominal_s = 1.0 / check.update_rate_hz;
  const double measured_s = 1e-9 * static_cast<double>(check.median_interval_ns);
  check.mismatch = std::abs(measured_s - nominal_s) > kImuRateTolerance * nominal_s;
  return check;
}

std::string ImuRateCheck::Warning(const std::string& sensors_yaml) const {
  if (!mismatch) return "";
  // Division (correctly rounded) rather than * 1e-6: 3333333 ns prints as 3.333333.
  const std::string period_ms = FormatDouble(static_cast<double>(median_interval_ns) / 1e6);
  return sensors_yaml + ": imu0.update_rate is " + FormatDouble(update_rate_hz) + " Hz (a " +
         FormatDouble(1e3 / update_rate_hz) + " ms period), but the median interval of " +
         "imu0/data.csv is " + period_ms + " ms (" + FormatFixed(measured_rate_hz, 2) +
         " Hz). estimate and compare discretise the IMU noise (and judge gaps) with the " +
         "measured " + period_ms +
         " ms. Set update_rate: " + FormatDouble(std::round(measured_rate_hz * 100.0) / 100.0) +
         " in sensors.yaml, or fix the timestamps if they are the wrong ones";
}

void CheckGravityAgainstImu(const AslDataset& dataset, const std::filesystem::path& sensors_yaml) {
  const std::vector<ImuSample>& imu = dataset.imu;
  if (imu.size() < 2) return;
  std::array<std::vector<double>, 3> force;
  int64_t first_ns = 0, last_ns = 0;
  for (int c = 0; c < kDatasetCameras; ++c) {
    if (!dataset.sensors.cams[c]) continue;
    const Eigen::Quaterniond q_C_I = dataset.sensors.cams[c]->T_I_C.rotation().conjugate();
    for (const VoMeasurement& row : dataset.vo[c]) {
      const auto after =
          std::lower_bound(imu.begin(), imu.end(), row.t_ns,
                           [](const ImuSample& sample, int64_t t) { return sample.t_ns < t; });
      auto nearest = after;
      if (after == imu.end() ||
          (after != imu.begin() && row.t_ns - std::prev(after)->t_ns < after->t_ns - row.t_ns))
        nearest = std::prev(after);
      if (std::abs(nearest->t_ns - row.t_ns) > 50'000'000) continue;
      const Eigen::Vector3d f_T = row.T_T_C.rotation() * (q_C_I * nearest->accel);
      for (int k = 0; k < 3; ++k) force[k].push_back(f_T[k]);
      first_ns = force[0].size() == 1 ? row.t_ns : std::min(first_ns, row.t_ns);
      last_ns = std::max(last_ns, row.t_ns);
    }
  }
  const size_t n = force[0].size();
  if (n < static_cast<size_t>(kMinGravityCheckRows) || last_ns - first_ns < 10'000'000'000) return;
  const Eigen::Vector3d median(Median(force[0]), Median(force[1]), Median(force[2]));
  const Eigen::Vector3d& g = dataset.sensors.gravity_T;
  if ((median + g).norm() <= kMaxGravityMismatch) return;
  const auto vec = [](const Eigen::Vector3d& v) {
    // Rounded first, + 0.0 turning -0 into 0: "-0.00" would read as a sign that matters.
    const auto cm = [](double x) { return FormatFixed(std::round(x * 100.0) / 100.0 + 0.0, 2); };
    return "[" + cm(v.x()) + ", " + cm(v.y()) + ", " + cm(v.z()) + "]";
  };
  throw InputError(
      sensors_yaml, 0,
      "gravity_T is " + vec(g) + " m/s^2, but the accelerometer, rotated into T by the VO " +
          "attitudes of " + std::to_string(n) + " rows, reads a median specific force of " +
          vec(median) + " m/s^2: the data's gravity_T is about " + vec(-median),
      "check the sign of gravity_T (it points down: [0, 0, -9.81] for a z-up target frame; [0, 0, "
      "0] only in free fall), the rotation of each camera's T_imu_cam, and the quaternion order "
      "of vo0/data.csv and vo1/data.csv (w, x, y, z after the position)");
}

std::string GroundTruthRotationWarning(const AslDataset& dataset) {
  if (!dataset.ground_truth || dataset.ground_truth->size() < 2 || dataset.imu.size() < 2)
    return "";
  const std::vector<GroundTruthState>& gt = *dataset.ground_truth;
  const std::vector<ImuSample>& imu = dataset.imu;
  std::array<std::vector<double>, 3> error;  // per window, rad/s: ground truth against gyro
  std::vector<double> rate;                  // per window, the gyro's mean rate
  size_t k = 0;                              // IMU sample at or before the window's start
  for (size_t i = 0; i < gt.size();) {
    size_t j = i + 1;
    while (j < gt.size() && gt[j].t_ns - gt[i].t_ns < kGroundTruthCheckWindowNs) ++j;
    if (j >= gt.size()) break;
    const int64_t t0 = gt[i].t_ns, t1 = gt[j].t_ns;
    const size_t start = i;
    i = j;
    if (t0 < imu.front().t_ns || t1 > imu.back().t_ns || t1 - t0 > 2 * kGroundTruthCheckWindowNs)
      continue;
    while (k + 1 < imu.size() && imu[k + 1].t_ns <= t0) ++k;
    // The gyro held over each sample's interval, clipped to [t0, t1]; no integral over a gap.
    Eigen::Quaterniond dq_gyro = Eigen::Quaterniond::Identity();
    bool gap = false;
    for (size_t m = k; m + 1 < imu.size() && imu[m].t_ns < t1; ++m) {
      const int64_t a = std::max(imu[m].t_ns, t0), b = std::min(imu[m + 1].t_ns, t1);
      gap = gap || imu[m + 1].t_ns - imu[m].t_ns > 100'000'000;
      if (b > a) dq_gyro = dq_gyro * ExpQuaternion<double>(imu[m].gyro * (1e-9 * (b - a)));
    }
    if (gap) continue;
    const double seconds = 1e-9 * static_cast<double>(t1 - t0);
    const Eigen::Quaterniond dq_gt =
        gt[start].T_T_I.rotation().conjugate() * gt[j].T_T_I.rotation();
    const Eigen::Vector3d e = LogQuaternion<double>(dq_gt.conjugate() * dq_gyro) / seconds;
    for (int c = 0; c < 3; ++c) error[c].push_back(e[c]);
    rate.push_back(LogQuaternion<double>(dq_gyro).norm() / seconds);
  }
  const size_t n = rate.size();
  if (n < 10) return "";
  // A gyro bias is a constant error: its median is removed first (a turn-on bias of 0.05 rad/s
  // left 0.0007 rad/s on the simulator's flight, a swapped quaternion 0.034).
  const Eigen::Vector3d bias(Median(error[0]), Median(error[1]), Median(error[2]));
  std::vector<double> residual(n);
  for (size_t w = 0; w < n; ++w)
    residual[w] = (Eigen::Vector3d(error[0][w], error[1][w], error[2][w]) - bias).norm();
  const double median_residual = Median(residual), median_rate = Median(rate);
  if (median_residual <= kMaxGroundTruthRateMismatch || median_residual <= 0.5 * median_rate)
    return "";
  return "the ground truth's attitude does not follow the gyro: over " + std::to_string(n) +
         " windows of " + FormatDouble(1e-9 * kGroundTruthCheckWindowNs) +
         " s its rate differs from the gyro's by " + FormatFixed(median_residual, 3) +
         " rad/s (median, a constant bias removed; the gyro turns at " +
         FormatFixed(median_rate, 3) +
         " rad/s), so its ATE and NEES mean little. Check the quaternion order of "
         "state_groundtruth_estimate0/data.csv (w, x, y, z after the position), that it is "
         "T_T_I of the IMU, not of another body frame, and that its timestamps share the IMU's "
         "clock";
}

ImuRateCheck UseMeasuredImuRate(AslDataset* dataset) {
  const ImuRateCheck check = CheckImuRate(*dataset);
  if (check.mismatch) dataset->sensors.imu.update_rate_hz = check.measured_rate_hz;
  return check;
}

AslDataset ReadAslDatasetForEstimation(const std::filesystem::path& dir,
                                       std::vector<std::string>* warnings) {
  AslDataset dataset = ReadAslDataset(dir);
  const std::filesystem::path sensors_yaml = dir / "sensors.yaml";
  CheckGravityAgainstImu(dataset, sensors_yaml);
  if (std::string gt = GroundTruthRotationWarning(dataset); !gt.empty())
    warnings->push_back(std::move(gt));
  // A wrong update_rate would discretise the IMU noise with the wrong period (docs/formats.md).
  if (const ImuRateCheck rate = UseMeasuredImuRate(&dataset); rate.mismatch)
    warnings->push_back(rate.Warning(sensors_yaml.string()));
  return dataset;
}

std::vector<StreamSummary> SummarizeAslDataset(const AslDataset& dataset) {
  std::vector<StreamSummary> summaries;
  summaries.push_back(Summarize("imu0", Times(dataset.imu)));
  for (int c = 0; c < kDatasetCameras; ++c)
    summaries.push_back(Summarize(VoKey(c), Times(dataset.vo[c])));
  if (dataset.ground_truth)
    summaries.push_back(Summarize(kGroundTruthFolder, Times(*dataset.ground_truth)));
  for (int c = 0; c < kDatasetCameras; ++c) {
    if (!dataset.images[c].empty())
      summaries.push_back(SummarizeImages(CameraKey(c), dataset.images[c]));
  }
  return summaries;
}

std::string FormatStreamSummary(const StreamSummary& s) {
  if (s.count == 0) return s.name + ": empty";
  char figures[160];
  std::snprintf(figures, sizeof(figures), " (%.3f s), mean %.2f Hz, largest gap %.3f s",
                static_cast<double>(s.last_ns - s.first_ns) * 1e-9, s.mean_rate_hz,
                static_cast<double>(s.max_gap_ns) * 1e-9);
  std::string missing;
  if (s.missing_files > 0)
    missing = "; " + std::to_string(s.missing_files) +
              " listed files missing (first: " + s.first_missing + ")";
  return s.name + ": " + std::to_string(s.count) + (s.count == 1 ? " row, " : " rows, ") +
         FormatNanosecondsAsSeconds(s.first_ns) + " s to " + FormatNanosecondsAsSeconds(s.last_ns) +
         " s" + figures + missing;
}

}  // namespace dualspec::io
