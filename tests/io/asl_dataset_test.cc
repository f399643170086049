// The ASL/EuRoC rendezvous dataset: round trip, the spec's headers and quaternion order, and
// every malformed input with its file:line or key.
#include "estimation/io/asl_dataset.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "tests/io/io_test_util.h"
#include "tests/test_support.h"

namespace dualspec::io {
namespace {

using testing::ErrorMessage;
using testing::FirstLine;
using testing::LineOf;
using testing::ListDir;
using testing::ReadText;
using testing::Replace;
using testing::WriteText;

// The header lines of the interface specification, verbatim.
const char kImuHeader[] =
    "#timestamp [ns],w_RS_S_x,w_RS_S_y,w_RS_S_z [rad s^-1],a_RS_S_x,a_RS_S_y,a_RS_S_z [m s^-2]";
const char kVoHeader[] = "#timestamp [ns],p_TC_x,p_TC_y,p_TC_z [m],q_TC_w,q_TC_x,q_TC_y,q_TC_z";
const char kGroundTruthHeader[] =
    "#timestamp,p_x,p_y,p_z,q_w,q_x,q_y,q_z,v_x,v_y,v_z,bw_x,bw_y,bw_z,ba_x,ba_y,ba_z";
const char kImageHeader[] = "#timestamp [ns],filename";

// A sensors.yaml as a user would write it from the spec (T_imu_cam as nested flow lists).
const char kSensorsYaml[] = R"(imu0:
  update_rate: 200.0
  gyroscope_noise_density: 1.6968e-04
  gyroscope_random_walk: 1.9393e-05
  accelerometer_noise_density: 2.0000e-3
  accelerometer_random_walk: 3.0000e-3
cam0:
  name: visible
  T_imu_cam: [[0, -1, 0, 0.05], [1, 0, 0, 0.01], [0, 0, 1, -0.02], [0, 0, 0, 1]]
  vo_sigma_position: [0.01, 0.02]
  vo_sigma_rotation: 0.005
cam1:
  name: thermal
  T_imu_cam:
  - [1.0, 0.0, 0.0, -0.05]
  - [0.0, 1.0, 0.0, 0.0]
  - [0.0, 0.0, 1.0, 0.0]
  - [0.0, 0.0, 0.0, 1.0]
  vo_sigma_position: [0.02, 0.03]
  vo_sigma_rotation: 0.01
gravity_T: [0.0, 0.0, -9.81]
)";

constexpr int64_t kT0 = 1403636579758555392LL;

SE3d RandomPose(std::mt19937* rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  return SE3d::Exp(
      (Vec6<double>() << n(*rng), n(*rng), n(*rng), n(*rng), n(*rng), n(*rng)).finished());
}

AslDataset MakeDataset() {
  std::mt19937 rng(5);
  std::normal_distribution<double> n(0.0, 1.0);
  AslDataset d;
  d.sensors.imu.update_rate_hz = 200.0;
  d.sensors.imu.gyroscope_noise_density = 1.6968e-04;
  d.sensors.imu.gyroscope_random_walk = 1.9393e-05;
  d.sensors.imu.accelerometer_noise_density = 2.0e-3;
  d.sensors.imu.accelerometer_random_walk = 3.0e-3;
  d.sensors.cams[0] = CameraSensorConfig{"visible", RandomPose(&rng), 0.01, 0.02, 0.005};
  d.sensors.cams[1] = CameraSensorConfig{"thermal", RandomPose(&rng), 0.02, 0.03, 0.01};
  d.sensors.gravity_T = Eigen::Vector3d(0.1, -0.2, -9.81);
  for (int i = 0; i <= 200; ++i) {
    ImuSample s;
    s.t_ns = kT0 + i * 5000000LL;
    s.gyro = Eigen::Vector3d(n(rng), n(rng), n(rng));
    s.accel = Eigen::Vector3d(n(rng), n(rng), n(rng)) * 10.0;
    d.imu.push_back(s);
  }
  for (int i = 0; i < 20; ++i)
    d.vo[0].push_back({kT0 + 1234567 + i * 50000000LL, RandomPose(&rng), 0});
  // vo[1] stays empty: the thermal camera is blinded.
  d.ground_truth.emplace();
  for (int i = 0; i < 50; ++i) {
    GroundTruthState s;
    s.t_ns = kT0 + i * 20000000LL + 1;
    s.T_T_I = RandomPose(&rng);
    s.v_T_I = Eigen::Vector3d(n(rng), n(rng), n(rng));
    s.b_g = Eigen::Vector3d(n(rng), n(rng), n(rng)) * 1e-3;
    s.b_a = Eigen::Vector3d(n(rng), n(rng), n(rng)) * 1e-2;
    d.ground_truth->push_back(s);
  }
  for (int i = 0; i < 3; ++i) {
    const int64_t t = kT0 + i * 50000000LL;
    d.images[0].push_back({t, std::to_string(t) + ".png"});
  }
  return d;
}

void WriteImageFiles(const std::filesystem::path& dir, const AslDataset& d) {
  for (int c = 0; c < kDatasetCameras; ++c)
    for (const ImageEntry& image : d.images[c]) WriteText(ImagePath(dir, c, image), "png");
}

void ExpectSamePose(const SE3d& a, const SE3d& b) {
  EXPECT_EQ(a.translation(), b.translation());
  EXPECT_LT(PoseDistance(a, b).first, 1e-15);
}

TEST(AslDataset, RoundTrip) {
  const auto dir = dualspec::testing::ScratchDir("asl");
  const AslDataset d = MakeDataset();
  WriteAslDataset(dir, d);
  WriteImageFiles(dir, d);
  const AslDataset back = ReadAslDataset(dir);

  const ImuNoiseParams& a = d.sensors.imu;
  const ImuNoiseParams& b = back.sensors.imu;
  EXPECT_EQ(a.update_rate_hz, b.update_rate_hz);
  EXPECT_EQ(a.gyroscope_noise_density, b.gyroscope_noise_density);
  EXPECT_EQ(a.gyroscope_random_walk, b.gyroscope_random_walk);
  EXPECT_EQ(a.accelerometer_noise_density, b.accelerometer_noise_density);
  EXPECT_EQ(a.accelerometer_random_walk, b.accelerometer_random_walk);
  for (int c = 0; c < kDatasetCameras; ++c) {
    ASSERT_TRUE(back.sensors.cams[c].has_value());
    const CameraSensorConfig& x = *d.sensors.cams[c];
    const CameraSensorConfig& y = *back.sensors.cams[c];
    EXPECT_EQ(x.name, y.name);
    EXPECT_LT(PoseDistance(x.T_I_C, y.T_I_C).first, 1e-14);
    EXPECT_LT(PoseDistance(x.T_I_C, y.T_I_C).second, 1e-14);
    EXPECT_EQ(x.vo_sigma_position_base, y.vo_sigma_position_base);
    EXPECT_EQ(x.vo_sigma_position_per_metre, y.vo_sigma_position_per_metre);
    EXPECT_EQ(x.vo_sigma_rotation, y.vo_sigma_rotation);
  }
  EXPECT_EQ(back.sensors.gravity_T, d.sensors.gravity_T);

  ASSERT_EQ(back.imu.size(), d.imu.size());
  for (size_t i = 0; i < d.imu.size(); ++i) {
    EXPECT_EQ(back.imu[i].t_ns, d.imu[i].t_ns);
    EXPECT_EQ(back.imu[i].gyro, d.imu[i].gyro);
    EXPECT_EQ(back.imu[i].accel, d.imu[i].accel);
  }
  ASSERT_EQ(back.vo[0].size(), d.vo[0].size());
  for (size_t i = 0; i < d.vo[0].size(); ++i) {
    EXPECT_EQ(back.vo[0][i].t_ns, d.vo[0][i].t_ns);
    EXPECT_EQ(back.vo[0][i].camera, 0);
    ExpectSamePose(back.vo[0][i].T_T_C, d.vo[0][i].T_T_C);
  }
  EXPECT_TRUE(back.vo[1].empty());
  ASSERT_TRUE(back.ground_truth.has_value());
  ASSERT_EQ(back.ground_truth->size(), d.ground_truth->size());
  for (size_t i = 0; i < d.ground_truth->size(); ++i) {
    const GroundTruthState& x = (*d.ground_truth)[i];
    const GroundTruthState& y = (*back.ground_truth)[i];
    EXPECT_EQ(x.t_ns, y.t_ns);
    ExpectSamePose(x.T_T_I, y.T_T_I);
    EXPECT_EQ(x.v_T_I, y.v_T_I);
    EXPECT_EQ(x.b_g, y.b_g);
    EXPECT_EQ(x.b_a, y.b_a);
  }
  ASSERT_EQ(back.images[0].size(), 3u);
  EXPECT_EQ(back.images[0][1].t_ns, d.images[0][1].t_ns);
  EXPECT_EQ(back.images[0][1].filename, d.images[0][1].filename);
  EXPECT_TRUE(back.images[1].empty());
}

TEST(AslDataset, WritesTheSpecHeaders) {
  const auto dir = dualspec::testing::ScratchDir("asl");
  WriteAslDataset(dir, MakeDataset());
  EXPECT_EQ(FirstLine(dir / "imu0" / "data.csv"), kImuHeader);
  EXPECT_EQ(FirstLine(dir / "vo0" / "data.csv"), kVoHeader);
  EXPECT_EQ(ReadText(dir / "vo1" / "data.csv"), std::string(kVoHeader) + "\n");  // blinded
  EXPECT_EQ(FirstLine(dir / "state_groundtruth_estimate0" / "data.csv"), kGroundTruthHeader);
  EXPECT_EQ(FirstLine(dir / "cam0" / "data.csv"), kImageHeader);
  EXPECT_FALSE(std::filesystem::exists(dir / "cam1"));
  const std::string sensors = ReadText(dir / "sensors.yaml");
  EXPECT_CONTAINS(sensors, "\nimu0:\n  update_rate: 200.0\n  gyroscope_noise_density: ");
  EXPECT_CONTAINS(sensors, "\ncam1:\n  name: thermal\n  T_imu_cam:\n  - [");
  EXPECT_CONTAINS(sensors, "  vo_sigma_position: [0.02, 0.03]\n  vo_sigma_rotation: 0.01\n");
  EXPECT_CONTAINS(sensors, "\ngravity_T: [0.1, -0.2, -9.81]\n");
}

TEST(AslDataset, HandWrittenFilesFollowTheSpecQuaternionOrder) {
  const auto dir = dualspec::testing::ScratchDir("asl");
  WriteText(dir / "sensors.yaml", kSensorsYaml);
  WriteText(
      dir / "imu0" / "data.csv",
      std::string(kImuHeader) + "\n1000,0.1,0.2,0.3,0.0,0.0,9.81\n1005,0.1,0.2,0.3,0,0,9.8\n");
  // Row 1: w,x,y,z = cos45,0,0,sin45: +90 degrees about z. Row 2: w,x,y,z = 0,1,0,0: 180 about x
  // (read as x,y,z,w it would be 180 degrees about y).
  WriteText(dir / "vo0" / "data.csv", std::string(kVoHeader) +
                                          "\n1000,1.0,2.0,3.0,0.7071067811865476,0.0,0.0,"
                                          "0.7071067811865476\n2000,0,0,0,0,1,0,0\n");
  WriteText(dir / "state_groundtruth_estimate0" / "data.csv",
            std::string(kGroundTruthHeader) +
                "\n1000,1,2,3,0.7071067811865476,0,0,0.7071067811865476,4,5,6,7,8,9,10,11,12\n");
  const AslDataset d = ReadAslDataset(dir);

  ASSERT_EQ(d.vo[0].size(), 2u);
  EXPECT_TRUE((d.vo[0][0].T_T_C.rotation() * Eigen::Vector3d::UnitX())
                  .isApprox(Eigen::Vector3d::UnitY(), 1e-12));
  EXPECT_EQ(d.vo[0][0].T_T_C.translation(), Eigen::Vector3d(1, 2, 3));
  EXPECT_TRUE((d.vo[0][1].T_T_C.rotation() * Eigen::Vector3d::UnitY())
                  .isApprox(-Eigen::Vector3d::UnitY(), 1e-12));
  EXPECT_TRUE((d.vo[0][1].T_T_C.rotation() * Eigen::Vector3d::UnitX())
                  .isApprox(Eigen::Vector3d::UnitX(), 1e-12));
  EXPECT_TRUE(d.vo[1].empty()) << "vo1 missing = blinded";

  ASSERT_TRUE(d.ground_truth.has_value());
  const GroundTruthState& s = d.ground_truth->front();
  EXPECT_TRUE((s.T_T_I.rotation() * Eigen::Vector3d::UnitX()).isApprox(Eigen::Vector3d::UnitY()));
  EXPECT_EQ(s.v_T_I, Eigen::Vector3d(4, 5, 6));
  EXPECT_EQ(s.b_g, Eigen::Vector3d(7, 8, 9));
  EXPECT_EQ(s.b_a, Eigen::Vector3d(10, 11, 12));

  ASSERT_EQ(d.imu.size(), 2u);
  EXPECT_EQ(d.imu[0].gyro, Eigen::Vector3d(0.1, 0.2, 0.3));
  EXPECT_EQ(d.imu[0].accel, Eigen::Vector3d(0, 0, 9.81));

  // T_imu_cam as a list of rows: the first row is the first matrix row.
  const SE3d& T_I_C0 = d.sensors.cams[0]->T_I_C;
  EXPECT_TRUE((T_I_C0 * Eigen::Vector3d::Zero()).isApprox(Eigen::Vector3d(0.05, 0.01, -0.02)));
  EXPECT_TRUE((T_I_C0.rotation() * Eigen::Vector3d::UnitX()).isApprox(Eigen::Vector3d::UnitY()));
  EXPECT_EQ(d.sensors.cams[0]->name, "visible");
  EXPECT_EQ(d.sensors.cams[0]->VoSigmaPosition(2.0), 0.01 + 0.02 * 2.0);
  EXPECT_EQ(d.sensors.gravity_T, Eigen::Vector3d(0, 0, -9.81));
  EXPECT_FALSE(d.images[0].size());
}

TEST(AslDataset, ExtraColumnsAndEurocsOwnHeadersAreAccepted) {
  // The spec: "Extra keys and columns may be added"; EuRoC's ground truth has its own names.
  const auto dir = dualspec::testing::ScratchDir("asl");
  WriteText(dir / "sensors.yaml", kSensorsYaml);
  WriteText(dir / "imu0" / "data.csv",
            std::string(kImuHeader) + ",temperature [C]\n1000,0.1,0.2,0.3,0,0,9.81,21.5\n");
  WriteText(dir / "vo0" / "data.csv",
            std::string(kVoHeader) + ",inliers,score\n1000,1,2,3,0,1,0,0,153,0.9\n");
  WriteText(dir / "state_groundtruth_estimate0" / "data.csv",
            "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], "
            "q_RS_y [], q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], "
            "b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], "
            "b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]\n"
            "1000,1,2,3,1,0,0,0,4,5,6,7,8,9,10,11,12\n");
  const AslDataset d = ReadAslDataset(dir);
  ASSERT_EQ(d.imu.size(), 1u);
  EXPECT_EQ(d.imu[0].accel, Eigen::Vector3d(0, 0, 9.81));
  ASSERT_EQ(d.vo[0].size(), 1u);
  EXPECT_EQ(d.vo[0][0].T_T_C.translation(), Eigen::Vector3d(1, 2, 3));
  EXPECT_TRUE((d.vo[0][0].T_T_C.rotation() * Eigen::Vector3d::UnitY())
                  .isApprox(-Eigen::Vector3d::UnitY(), 1e-12));  // w,x,y,z = 0,1,0,0
  ASSERT_TRUE(d.ground_truth.has_value());
  EXPECT_EQ(d.ground_truth->front().b_a, Eigen::Vector3d(10, 11, 12));
}

TEST(AslDataset, BlindedAndPoweredDownStreams) {
  const auto dir = dualspec::testing::ScratchDir("asl");
  WriteText(dir / "sensors.yaml", kSensorsYaml);
  WriteText(dir / "imu0" / "data.csv", std::string(kImuHeader) + "\n");  // header only
  WriteText(dir / "vo0" / "data.csv", std::string(kVoHeader) + "\n");
  const AslDataset d = ReadAslDataset(dir);
  EXPECT_TRUE(d.imu.empty());
  EXPECT_TRUE(d.vo[0].empty());
  EXPECT_TRUE(d.vo[1].empty());
  EXPECT_FALSE(d.ground_truth.has_value());

  // Without camera sections, empty VO streams are still fine.
  const std::string no_cams = kSensorsYaml;
  WriteText(dir / "sensors.yaml",
            no_cams.substr(0, no_cams.find("cam0:")) + "gravity_T: [0.0, 0.0, 0.0]\n");
  const AslDataset free_fall = ReadAslDataset(dir);
  EXPECT_FALSE(free_fall.sensors.cams[0].has_value());
  EXPECT_EQ(free_fall.sensors.gravity_T, Eigen::Vector3d::Zero());
}

TEST(AslDataset, AStreamBehindABrokenLinkIsNotTakenAsMissing) {
  // A missing stream is a blinded sensor; a link to nowhere (or a loop) is a mistake to name.
  const auto dir = dualspec::testing::ScratchDir("asl");
  WriteText(dir / "sensors.yaml", kSensorsYaml);
  WriteText(dir / "imu0" / "data.csv", std::string(kImuHeader) + "\n");
  std::filesystem::create_directories(dir / "vo1");
  std::filesystem::create_symlink(dir / "elsewhere.csv", dir / "vo1" / "data.csv");
  EXPECT_CONTAINS(ErrorMessage([&] { ReadAslDataset(dir); }),
                  (dir / "vo1" / "data.csv").string() + ": a link that does not resolve (to '" +
                      (dir / "elsewhere.csv").string() + "'");
  std::filesystem::remove(dir / "vo1" / "data.csv");
  std::filesystem::create_symlink(dir / "vo1" / "data.csv", dir / "vo1" / "data.csv");  // a loop
  EXPECT_CONTAINS(ErrorMessage([&] { ReadAslDataset(dir); }), "a link that does not resolve");
  std::filesystem::remove(dir / "vo1" / "data.csv");
  EXPECT_TRUE(ReadAslDataset(dir).vo[1].empty());  // absent: a blinded sensor, as before
}

TEST(AslDataset, AFileWhereAStreamFolderBelongsIsAnError) {
  // A wrong layout, not a powered-down sensor (it had been read as an empty stream, exit 0).
  const auto dir = dualspec::testing::ScratchDir("asl_file_stream");
  WriteText(dir / "sensors.yaml", kSensorsYaml);
  WriteText(dir / "imu0" / "data.csv", std::string(kImuHeader) + "\n");
  for (const char* stream : {"vo0", "cam1", "state_groundtruth_estimate0"}) {
    WriteText(dir / stream, "x\n");
    EXPECT_CONTAINS(ErrorMessage([&] { ReadAslDataset(dir); }),
                    (dir / stream).string() + ": is a file, not a folder");
    std::filesystem::remove(dir / stream);
  }
  std::filesystem::create_symlink(dir / "nowhere", dir / "vo0");  // a link to nowhere: named so
  EXPECT_CONTAINS(ErrorMessage([&] { ReadAslDataset(dir); }), "a link that does not resolve");
  std::filesystem::remove(dir / "vo0");
  EXPECT_TRUE(ReadAslDataset(dir).vo[0].empty());
}

TEST(AslDataset, QuaternionSlightlyOffUnitIsNormalised) {
  const auto dir = dualspec::testing::ScratchDir("asl");
  WriteText(dir / "vo.csv", std::string(kVoHeader) + "\n1,0,0,0,1.0005,0,0,0\n");
  const std::vector<VoMeasurement> vo = ReadVoCsv(dir / "vo.csv", 1);
  ASSERT_EQ(vo.size(), 1u);
  EXPECT_NEAR(vo[0].T_T_C.rotation().norm(), 1.0, 1e-15);
  EXPECT_EQ(vo[0].camera, 1);
}

struct FileCase {
  const char* name;
  std::string file;  // relative to the dataset
  std::string text;
  std::string expected;  // after "<dir>/<file>"
};

TEST(AslDataset, MalformedStreamsNameFileAndLine) {
  const std::string imu = std::string(kImuHeader) + "\n";
  const std::string vo = std::string(kVoHeader) + "\n";
  const std::vector<FileCase> cases = {
      {"unsorted imu", "imu0/data.csv", imu + "1000,0,0,0,0,0,9.8\n900,0,0,0,0,0,9.8\n",
       ":3: timestamp 900 is earlier than 1000 on line 2"},
      {"duplicate imu", "imu0/data.csv", imu + "1000,0,0,0,0,0,9.8\n1000,0,0,0,0,0,9.8\n",
       ":3: duplicate timestamp 1000 (also on line 2)"},
      {"nan imu", "imu0/data.csv", imu + "1000,0,0,0,nan,0,9.8\n",
       ":2: column 5 (a_RS_S_x): 'nan' is not finite"},
      {"short imu row", "imu0/data.csv", imu + "1000,0,0,0,0,9.8\n",
       ":2: expected 7 fields, found 6 \u2014 every data row must follow the layout "
       "'timestamp [ns],w_RS_S_x,"},
      {"gyro beyond any range", "imu0/data.csv", imu + "1000,0,1e300,0,0,0,9.8\n",
       ":2: column 3 (w_RS_S_y): 1e+300 rad/s is beyond any gyroscope's range (|w| <= 100)"},
      {"accel beyond any range", "imu0/data.csv", imu + "1000,0,0,0,0,0,1e8\n",
       ":2: column 7 (a_RS_S_z [m s^-2]): 1e+08 m/s^2 is beyond any accelerometer's range"},
      {"vo position beyond any range", "vo0/data.csv", vo + "1000,0,0,1e300,1,0,0,0\n",
       ":2: column 4 (p_TC_z [m]): 1e+300 m is beyond any relative navigation (|p| <= 1e+08)"},
      {"ground truth velocity beyond any range", "state_groundtruth_estimate0/data.csv",
       std::string(kGroundTruthHeader) + "\n1000,0,0,0,1,0,0,0,0,-1e9,0,0,0,0,0,0,0\n",
       ":2: column 10 (v_y): -1e+09 m/s is beyond any relative navigation (|v| <= 1e+05)"},
      {"float timestamp", "imu0/data.csv", imu + "1000.5,0,0,0,0,0,9.8\n",
       ":2: column 1 (timestamp [ns]): '1000.5' is not an integer"},
      {"trailing garbage", "vo0/data.csv", vo + "1000,0,0,0.5m,1,0,0,0\n",
       ":2: column 4 (p_TC_z [m]): '0.5m' is not a number"},
      {"non-unit quaternion", "vo0/data.csv", vo + "1000,0,0,0,1,0,0,0\n2000,0,0,0,2,0,0,0\n",
       ":3: column 5 (q_TC_w) to column 8 (q_TC_z): quaternion norm is 2, not 1"},
      {"unsorted vo1", "vo1/data.csv", vo + "2000,0,0,0,1,0,0,0\n\n# note\n1000,0,0,0,1,0,0,0\n",
       ":5: timestamp 1000 is earlier than 2000 on line 2"},
      {"ground truth columns", "state_groundtruth_estimate0/data.csv",
       std::string(kGroundTruthHeader) + "\n1000,0,0,0,1,0,0,0,0,0,0,0,0,0,0,0\n",
       ":2: expected 17 fields, found 16"},
      {"vo header in x,y,z,w order", "vo0/data.csv",
       "#timestamp [ns],p_x,p_y,p_z,q_x,q_y,q_z,q_w\n1000,0,0,0,0,0,0,1\n",
       ":1: the header names column 5 'q_x' where the layout has 'q_TC_w'"},
      {"vo header in x,y,z,w order, separated by blanks", "vo0/data.csv",
       "# timestamp x y z qx qy qz qw\n1000,0,0,0,0,0,0,1\n",
       ":1: the header names column 5 'qx' where the layout has 'q_TC_w'"},
      {"column inserted before the pose", "vo0/data.csv",
       "#timestamp [ns],frame,p_TC_x,p_TC_y,p_TC_z,q_TC_w,q_TC_x,q_TC_y,q_TC_z\n"
       "1000,7,0,0,0,1,0,0,0\n",
       ":1: the header names column 3 'p_TC_x' where the layout has 'p_TC_y'"},
      {"image outside data/", "cam1/data.csv", std::string(kImageHeader) + "\n1000,../x.png\n",
       ":2: column 2 (filename): '../x.png' is not inside data/"},
  };
  for (const FileCase& c : cases) {
    SCOPED_TRACE(c.name);
    const auto dir = dualspec::testing::ScratchDir("asl");
    WriteText(dir / "sensors.yaml", kSensorsYaml);
    WriteText(dir / "imu0" / "data.csv", imu);
    WriteText(dir / c.file, c.text);
    const std::string msg = ErrorMessage([&] { ReadAslDataset(dir); });
    EXPECT_CONTAINS(msg, (dir / c.file).string() + c.expected);
  }
}

TEST(AslDataset, MalformedSensorsYamlNamesKeyAndLine) {
  struct Case {
    std::string from, to, line_of, expected;
  };
  const std::vector<Case> cases = {
      {"  gyroscope_random_walk: 1.9393e-05\n", "", "imu0:",
       "imu0: missing key 'gyroscope_random_walk' \u2014 add gyroscope_random_walk: "
       "<rad/s^2/sqrt(Hz)>"},
      {"gravity_T: [0.0, 0.0, -9.81]\n", "", "imu0:", "missing key 'gravity_T'"},
      {"imu0:", "imu1:", "imu1:", "missing key 'imu0'"},
      {"gravity_T: [0.0, 0.0, -9.81]", "gravity_T: [0.0, -9.81]", "gravity_T",
       "gravity_T: expected 3 numbers, found 2"},
      {"update_rate: 200.0", "update_rate: 0", "update_rate", "imu0.update_rate: must be positive"},
      {"accelerometer_random_walk: 3.0000e-3", "accelerometer_random_walk: -3.0e-3",
       "accelerometer_random_walk", "imu0.accelerometer_random_walk: must not be negative"},
      {"update_rate: 200.0", "update_rate: 1e-6", "update_rate",
       "imu0.update_rate: update_rate 1e-06 Hz is outside [1, 1e+05]"},
      {"gyroscope_noise_density: 1.6968e-04", "gyroscope_noise_density: 1.0e300",
       "gyroscope_noise_density",
       "imu0.gyroscope_noise_density: 1e+300 rad/s/sqrt(Hz) is beyond any real IMU (at most 1)"},
      {"gravity_T: [0.0, 0.0, -9.81]", "gravity_T: [0.0, 0.0, -1e300]", "gravity_T",
       "gravity_T: |gravity_T| = 1e+300 m/s^2 is not a gravity (at most 100)"},
      {"gyroscope_noise_density: 1.6968e-04", "gyroscope_noise_density: .nan",
       "gyroscope_noise_density", "imu0.gyroscope_noise_density: '.nan' is not finite"},
      {"gyroscope_noise_density: 1.6968e-04", "gyroscope_noise_density: 1e-320",
       "gyroscope_noise_density",
       "imu0.gyroscope_noise_density: 1e-320 rad/s/sqrt(Hz) is below any real IMU (at least "
       "1e-12, or 0 for an ideal sensor)"},
      {"vo_sigma_rotation: 0.005", "vo_sigma_rotation: 1e308", "vo_sigma_rotation",
       "cam0.vo_sigma_rotation: 1e+308 rad is outside [1e-09, pi] \u2014 write the VO rotation "
       "standard deviation in radians (not degrees)"},
      {"vo_sigma_rotation: 0.005", "vo_sigma_rotation: 5.0", "vo_sigma_rotation",
       "cam0.vo_sigma_rotation: 5 rad is outside [1e-09, pi]"},
      {"vo_sigma_position: [0.01, 0.02]", "vo_sigma_position: [1e308, 0.02]", "vo_sigma_position",
       "cam0.vo_sigma_position: [1e+308, 0.02] is outside any VO's range"},
      {"vo_sigma_position: [0.01, 0.02]", "vo_sigma_position: [1e-320, 0]", "vo_sigma_position",
       "cam0.vo_sigma_position: [1e-320, 0] is outside any VO's range"},
      {"  name: thermal\n", "", "cam1:", "cam1: missing key 'name'"},
      {"  vo_sigma_rotation: 0.005\n", "", "cam0:", "cam0: missing key 'vo_sigma_rotation'"},
      {"vo_sigma_position: [0.01, 0.02]", "vo_sigma_position: 0.01", "vo_sigma_position",
       "cam0.vo_sigma_position: expected a list, found a single value '0.01'"},
      {"vo_sigma_position: [0.01, 0.02]", "vo_sigma_position: [0.01]", "vo_sigma_position",
       "cam0.vo_sigma_position: expected 2 values [base, per_metre], found 1"},
      {"vo_sigma_position: [0.01, 0.02]", "vo_sigma_position: [0, 0]", "vo_sigma_position",
       "cam0.vo_sigma_position: base and per_metre must be >= 0 and not both 0"},
      {"[[0, -1, 0, 0.05], [1, 0, 0, 0.01], [0, 0, 1, -0.02], [0, 0, 0, 1]]",
       "[[0, -1, 0, 0.05], [1, 0, 0, 0.01], [0, 0, 1, -0.02]]", "T_imu_cam",
       "cam0.T_imu_cam: expected 4 rows, found 3"},
      {"[[0, -1, 0, 0.05], [1, 0, 0, 0.01]", "[[0, -1, 0, 0.05], [1, 0.5, 0, 0.01]", "T_imu_cam",
       "cam0.T_imu_cam: rotation block is not orthonormal"},
      {"  - [0.0, 0.0, 1.0, 0.0]\n", "  - [0.0, 0.0, 1.0, zero]\n", "zero",
       "cam1.T_imu_cam[2][3]: 'zero' is not a number"},
      {"[[0, -1, 0, 0.05], [1, 0, 0, 0.01], [0, 0, 1, -0.02]",
       "[[0, -1, 0, 50], [1, 0, 0, 10], [0, 0, 1, -20]", "T_imu_cam",
       "cam0.T_imu_cam: the camera is 54.772 m from the IMU; a rig's is at most 10 m \u2014 write "
       "the translation in metres (not millimetres)"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.expected);
    const auto dir = dualspec::testing::ScratchDir("asl");
    const std::string text = Replace(kSensorsYaml, c.from, c.to);
    WriteText(dir / "sensors.yaml", text);
    WriteText(dir / "imu0" / "data.csv", std::string(kImuHeader) + "\n");
    const std::string msg = ErrorMessage([&] { ReadAslDataset(dir); });
    EXPECT_CONTAINS(msg, (dir / "sensors.yaml").string() + ":" +
                             std::to_string(LineOf(text, c.line_of)) + ": " + c.expected);
  }
}

TEST(AslDataset, MissingPiecesAreReported) {
  const auto dir = dualspec::testing::ScratchDir("asl");
  EXPECT_CONTAINS(ErrorMessage([&] { ReadAslDataset(dir / "nope"); }),
                  (dir / "nope").string() + ": dataset directory not found");
  EXPECT_CONTAINS(ErrorMessage([&] { ReadAslDataset(dir); }),
                  (dir / "sensors.yaml").string() + ": file not found");
  WriteText(dir / "sensors.yaml", kSensorsYaml);
  const std::string msg = ErrorMessage([&] { ReadAslDataset(dir); });
  EXPECT_CONTAINS(msg, (dir / "imu0" / "data.csv").string() + ": no stream found");
  EXPECT_CONTAINS(msg, kImuHeader);
  // A powered-down IMU (spec: any stream may be missing) beside a VO stream is a dataset.
  WriteText(dir / "vo0" / "data.csv", std::string(kVoHeader) + "\n1,0,0,0,1,0,0,0\n");
  EXPECT_TRUE(ReadAslDataset(dir).imu.empty());
  std::filesystem::remove_all(dir / "vo0");

  // VO rows need the camera's extrinsics and noise.
  WriteText(dir / "imu0" / "data.csv", std::string(kImuHeader) + "\n");
  const std::string no_cam1 = Replace(kSensorsYaml, "cam1:", "unused_cam1:");
  WriteText(dir / "sensors.yaml", no_cam1);
  WriteText(dir / "vo1" / "data.csv", std::string(kVoHeader) + "\n1,0,0,0,1,0,0,0\n");
  EXPECT_CONTAINS(ErrorMessage([&] { ReadAslDataset(dir); }),
                  (dir / "sensors.yaml").string() +
                      ": vo1/data.csv has 1 rows but there is no cam1 section \u2014 add cam1");
}

TEST(AslDataset, FailedWriteWritesNothing) {
  const auto dir = dualspec::testing::ScratchDir("asl");
  AslDataset d = MakeDataset();
  d.ground_truth->back().b_a.z() = std::numeric_limits<double>::infinity();
  EXPECT_CONTAINS(ErrorMessage<OutputError>([&] { WriteAslDataset(dir / "ds", d); }),
                  (dir / "ds" / "state_groundtruth_estimate0" / "data.csv").string() +
                      ":51: refusing to write the non-finite value inf");
  EXPECT_TRUE(ListDir(dir).empty()) << "not even the directory";

  d = MakeDataset();
  d.sensors.cams[0].reset();
  EXPECT_CONTAINS(ErrorMessage<OutputError>([&] { WriteAslDataset(dir / "ds", d); }),
                  "refusing to write vo0 without a cam0 section");
  d = MakeDataset();
  d.sensors.imu.gyroscope_random_walk = -1.0;
  EXPECT_CONTAINS(ErrorMessage<OutputError>([&] { WriteAslDataset(dir / "ds", d); }),
                  "refusing to write imu0: gyroscope_random_walk must be finite and non-negative");
  d = MakeDataset();
  d.sensors.cams[1]->vo_sigma_rotation = 0.0;
  EXPECT_CONTAINS(ErrorMessage<OutputError>([&] { WriteAslDataset(dir / "ds", d); }),
                  "refusing to write cam1: vo_sigma_rotation outside [1e-09, pi] rad");
  d = MakeDataset();
  d.sensors.imu.gyroscope_noise_density = 1e-320;  // a zero variance once squared
  EXPECT_CONTAINS(ErrorMessage<OutputError>([&] { WriteAslDataset(dir / "ds", d); }),
                  "gyroscope_noise_density is below any real IMU");
  d = MakeDataset();
  std::swap(d.imu[3], d.imu[4]);
  EXPECT_CONTAINS(ErrorMessage<OutputError>([&] { WriteAslDataset(dir / "ds", d); }),
                  (dir / "ds" / "imu0" / "data.csv").string() + ":6: refusing to write timestamp");
  EXPECT_TRUE(ListDir(dir).empty());
}

TEST(AslDataset, Summary) {
  const AslDataset d = MakeDataset();
  const std::vector<StreamSummary> summaries = SummarizeAslDataset(d);
  ASSERT_EQ(summaries.size(), 5u);
  EXPECT_EQ(summaries[0].name, "imu0");
  EXPECT_EQ(summaries[0].count, 201u);
  EXPECT_EQ(summaries[0].first_ns, kT0);
  EXPECT_EQ(summaries[0].last_ns, kT0 + 1000000000LL);
  EXPECT_NEAR(summaries[0].mean_rate_hz, 200.0, 1e-9);
  EXPECT_EQ(summaries[0].max_gap_ns, 5000000);
  EXPECT_EQ(summaries[1].name, "vo0");
  EXPECT_EQ(summaries[1].count, 20u);
  EXPECT_NEAR(summaries[1].mean_rate_hz, 20.0, 1e-9);
  EXPECT_EQ(summaries[2].name, "vo1");
  EXPECT_EQ(summaries[2].count, 0u);
  EXPECT_EQ(summaries[3].name, "state_groundtruth_estimate0");
  EXPECT_EQ(summaries[4].name, "cam0");
  EXPECT_EQ(FormatStreamSummary(summaries[0]),
            "imu0: 201 rows, 1403636579.758555392 s to 1403636580.758555392 s (1.000 s), mean "
            "200.00 Hz, largest gap 0.005 s");
  EXPECT_EQ(FormatStreamSummary(summaries[2]), "vo1: empty");
}

TEST(AslDataset, MissingListedImagesAreCountedNotFatal) {
  // A copy of a dataset without (some of) its images: estimation does not read them.
  const auto dir = dualspec::testing::ScratchDir("asl");
  WriteText(dir / "sensors.yaml", kSensorsYaml);
  WriteText(dir / "imu0" / "data.csv", std::string(kImuHeader) + "\n1000,0,0,0,0,0,9.8\n");
  WriteText(dir / "cam0" / "data.csv",
            std::string(kImageHeader) + "\n1000,1000.png\n2000,2000.png\n3000,3000.png\n");
  WriteText(dir / "cam0" / "data" / "2000.png", "not read");
  const AslDataset d = ReadAslDataset(dir);
  ASSERT_EQ(d.images[0].size(), 3u);
  EXPECT_FALSE(d.images[0][0].present);
  EXPECT_TRUE(d.images[0][1].present);
  EXPECT_FALSE(d.images[0][2].present);
  const std::vector<StreamSummary> summaries = SummarizeAslDataset(d);
  ASSERT_EQ(summaries.back().name, "cam0");
  EXPECT_EQ(summaries.back().missing_files, 2u);
  EXPECT_CONTAINS(FormatStreamSummary(summaries.back()),
                  "; 2 listed files missing (first: 1000.png)");
}

// A 200 Hz stream of n samples from an epoch-like time.
AslDataset ImuAt200Hz(size_t n, double update_rate_hz) {
  AslDataset ds;
  ds.sensors.imu.update_rate_hz = update_rate_hz;
  for (size_t k = 0; k < n; ++k) {
    ImuSample s;
    s.t_ns = 1700000000000000000LL + static_cast<int64_t>(k) * 5000000;
    ds.imu.push_back(s);
  }
  return ds;
}

TEST(ImuRate, MedianIntervalAgainstUpdateRate) {
  // update_rate 1000 Hz on a 200 Hz log: said, with both values and what to fix.
  const ImuRateCheck wrong = CheckImuRate(ImuAt200Hz(1000, 1000.0));
  EXPECT_TRUE(wrong.mismatch);
  EXPECT_EQ(wrong.median_interval_ns, 5000000);
  EXPECT_EQ(wrong.measured_rate_hz, 200.0);
  const std::string message = wrong.Warning("DS/sensors.yaml");
  for (const char* part : {"DS/sensors.yaml: imu0.update_rate is 1000 Hz", "is 5 ms (200.00 Hz)",
                           "with the measured 5 ms", "Set update_rate: 200 in sensors.yaml"})
    EXPECT_NE(message.find(part), std::string::npos) << part << " in: " << message;
  // Within 5% (204 Hz: 2%) the file's rate stands; beyond it (185 Hz: the period 8% off) not.
  EXPECT_FALSE(CheckImuRate(ImuAt200Hz(1000, 204.0)).mismatch);
  EXPECT_EQ(CheckImuRate(ImuAt200Hz(1000, 204.0)).Warning("x"), "");
  EXPECT_TRUE(CheckImuRate(ImuAt200Hz(1000, 185.0)).mismatch);
  EXPECT_FALSE(CheckImuRate(ImuAt200Hz(1000, 200.0)).mismatch);
  // The median ignores dropouts (every 10th sample missing) and timestamp jitter.
  AslDataset gappy = ImuAt200Hz(1000, 200.0);
  std::mt19937_64 rng(5);
  std::uniform_int_distribution<int64_t> jitter(-200000, 200000);
  std::vector<ImuSample> kept;
  for (size_t k = 0; k < gappy.imu.size(); ++k) {
    if (k % 10 == 9) continue;
    ImuSample s = gappy.imu[k];
    s.t_ns += jitter(rng);
    kept.push_back(s);
  }
  gappy.imu = kept;
  const ImuRateCheck jittery = CheckImuRate(gappy);
  EXPECT_FALSE(jittery.mismatch);
  EXPECT_NEAR(static_cast<double>(jittery.median_interval_ns), 5e6, 1e5);
  // Too few samples to say anything.
  EXPECT_FALSE(CheckImuRate(ImuAt200Hz(1, 1000.0)).mismatch);
  EXPECT_FALSE(CheckImuRate(ImuAt200Hz(0, 1000.0)).mismatch);
}

TEST(ImuRate, TimestampsInAnotherUnitAreRefused) {
  // A 200 Hz log stamped in microseconds passes every row check; its median interval does not.
  const auto dir = dualspec::testing::ScratchDir("asl");
  std::string text = std::string(kImuHeader) + "\n";
  for (int k = 0; k < 20; ++k)
    text += std::to_string(1700000000000000LL + 5000 * k) + ",0,0,0,0,0,9.8\n";
  WriteText(dir / "imu0.csv", text);
  EXPECT_CONTAINS(ErrorMessage([&] { ReadImuCsv(dir / "imu0.csv"); }),
                  (dir / "imu0.csv").string() +
                      ": the median interval between IMU samples is 5000 ns (200000 Hz, where any "
                      "IMU has 1 Hz to 100 kHz): the timestamps are not in nanoseconds; read as "
                      "microseconds they would be 200.0 Hz");
}

// A static rig, level (R_T_I = I), z up: the accelerometer reads +g up; VO at 1 Hz for 20 s.
AslDataset LevelRigAtRest(const Eigen::Vector3d& data_gravity_T) {
  AslDataset ds;
  ds.sensors.gravity_T = Eigen::Vector3d(0, 0, -9.81);
  CameraSensorConfig cam;
  cam.T_I_C = SE3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY())),
                   Eigen::Vector3d(0.05, 0, 0));
  ds.sensors.cams[0] = cam;
  const int64_t t0 = 1700000000000000000LL;
  for (int k = 0; k <= 4000; ++k) {
    ImuSample s;
    s.t_ns = t0 + 5000000LL * k;
    s.accel = -data_gravity_T;
    ds.imu.push_back(s);
  }
  for (int k = 0; k < 20; ++k) {
    VoMeasurement row;
    row.t_ns = t0 + 1000000000LL * k + 1234567;
    row.T_T_C = SE3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(2, 0, 0)) * cam.T_I_C;
    // Every fourth row a gross outlier (a 0.4 rad turn): the median outvotes it.
    if (k % 4 == 0)
      row.T_T_C = SE3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitX())),
                       Eigen::Vector3d::Zero()) *
                  row.T_T_C;
    ds.vo[0].push_back(row);
  }
  return ds;
}

TEST(GravityCheck, TheAccelerometerMustAgreeWithGravityT) {
  const Eigen::Vector3d down(0, 0, -9.81);
  EXPECT_NO_THROW(CheckGravityAgainstImu(LevelRigAtRest(down), "DS/sensors.yaml"));
  // gravity_T with the sign flipped, and given as free fall, against data with gravity.
  AslDataset flipped = LevelRigAtRest(down);
  flipped.sensors.gravity_T = -down;
  const std::string msg = ErrorMessage([&] { CheckGravityAgainstImu(flipped, "DS/sensors.yaml"); });
  EXPECT_CONTAINS(msg,
                  "DS/sensors.yaml: gravity_T is [0.00, 0.00, 9.81] m/s^2, but the "
                  "accelerometer, rotated into T by the VO attitudes of 20 rows, reads a "
                  "median specific force of [0.00, 0.00, 9.81] m/s^2: the data's gravity_T "
                  "is about [0.00, 0.00, -9.81]");
  EXPECT_CONTAINS(msg, "check the sign of gravity_T");
  AslDataset free_fall = LevelRigAtRest(down);
  free_fall.sensors.gravity_T.setZero();
  EXPECT_THROW(CheckGravityAgainstImu(free_fall, "x"), InputError);
  // Free fall that is free fall passes; so does too little VO to judge.
  AslDataset really_free = LevelRigAtRest(Eigen::Vector3d::Zero());
  really_free.sensors.gravity_T.setZero();
  EXPECT_NO_THROW(CheckGravityAgainstImu(really_free, "x"));
  flipped.vo[0].resize(kMinGravityCheckRows - 1);
  EXPECT_NO_THROW(CheckGravityAgainstImu(flipped, "x"));
}

TEST(ImuRate, EstimatorsTakeTheMeasuredRateOnlyOnAMismatch) {
  AslDataset wrong = ImuAt200Hz(100, 1000.0);
  EXPECT_TRUE(UseMeasuredImuRate(&wrong).mismatch);
  EXPECT_EQ(wrong.sensors.imu.update_rate_hz, 200.0);  // exactly: 1e9 / 5000000
  EXPECT_EQ(wrong.sensors.imu.SamplePeriod(), 1.0 / 200.0);
  // Within the tolerance the file's value stays bit for bit.
  AslDataset close = ImuAt200Hz(100, 203.0);
  EXPECT_FALSE(UseMeasuredImuRate(&close).mismatch);
  EXPECT_EQ(close.sensors.imu.update_rate_hz, 203.0);
}

}  // namespace

TEST(AslDataset, ReadinessWarningsSayWhyEstimateWouldRefuse) {
  // validate had called these datasets valid without a word; estimate refuses each.
  AslDataset ds;
  EXPECT_CONTAINS(EstimateReadinessWarnings(ds).at(0), "imu0 has no rows");
  for (int k = 0; k < 100; ++k) {
    ImuSample s;
    s.t_ns = 1'000'000'000 + k * 5'000'000;
    ds.imu.push_back(s);
  }
  EXPECT_CONTAINS(EstimateReadinessWarnings(ds).at(0), "no VO rows");
  VoMeasurement m;
  m.t_ns = 100;  // long before the IMU
  ds.vo[0].push_back(m);
  EXPECT_CONTAINS(EstimateReadinessWarnings(ds).at(0),
                  "none of the 1 VO rows lies within imu0's time span (1.000000000 s to "
                  "1.495000000 s)");
  m.t_ns = 1'200'000'000;
  ds.vo[1].push_back(m);
  EXPECT_TRUE(EstimateReadinessWarnings(ds).empty());
  ds.imu.resize(2);
  ASSERT_EQ(EstimateReadinessWarnings(ds).size(), 2u);  // and the row is now outside the span
  EXPECT_CONTAINS(EstimateReadinessWarnings(ds).at(0), "imu0 has 2 rows: too few for estimate");
}

}  // namespace dualspec::io
