// The calibration-set renderer: truth corners are the exact projections, the pixel-centre
// convention, exact area integration, the sensor options (noise, column noise, gain, polarity,
// uneven heating, vignetting) and the set writer.
#include "calib/render/board_renderer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "calib/detect/image_set.h"
#include "estimation/io/board.h"
#include "estimation/io/camchain.h"
#include "estimation/io/csv.h"
#include "estimation/models/camera/camera.h"
#include "tests/test_support.h"

namespace dualspec::calib {
namespace {

// Distortion-free pinhole camera, principal point on a pixel centre.
CameraIntrinsics Pinhole(int width, int height, double f, double cx, double cy) {
  CameraIntrinsics c;
  c.model = CameraModelType::kPinholeRadtan;
  c.width = width;
  c.height = height;
  c.params.resize(8);
  c.params << f, f, cx, cy, 0.0, 0.0, 0.0, 0.0;
  return c;
}

// A fronto-parallel board at depth z whose corner (col, row) lies on the optical axis.
SE3d FrontoParallel(const CheckerboardSpec& board, int col, int row, double z,
                    double axis_offset_x = 0.0) {
  return SE3d(
      Eigen::Quaterniond::Identity(),
      Eigen::Vector3d(-col * board.square_size + axis_offset_x, -row * board.square_size, z));
}

SensorModel Clean(SensorModel sensor) {
  sensor.noise_sigma = 0.0;
  sensor.column_noise_sigma = 0.0;
  sensor.vignetting = 0.0;
  sensor.illumination_gradient = 0.0;
  return sensor;
}

TEST(BoardRenderer, TruthCornersAreTheProjectionsThroughTheTrueModel) {
  CalibrationSetSimulation sim;
  sim.rig = DefaultSimulationRig(160);
  sim.board = {9, 6, 0.04};
  sim.sensors = {DefaultVisibleSensor(), DefaultThermalSensor()};
  sim.num_pairs = 5;
  const std::vector<SimulatedView> views = SampleViews(sim);
  ASSERT_EQ(views.size(), 5u);
  // Independent path: the shared runtime camera, not the renderer's wrapper.
  for (int cam = 0; cam < 2; ++cam) {
    const std::optional<Camera> camera = Camera::Create(sim.rig.cameras[cam]);
    ASSERT_TRUE(camera);
    for (const SimulatedView& view : views) {
      ASSERT_TRUE(view.fully_in_view[cam]);
      const SE3d T_C_K = sim.rig.T_Ci_C0[cam] * view.T_C0_K;
      for (int row = 0; row < sim.board.rows; ++row) {
        for (int col = 0; col < sim.board.cols; ++col) {
          Eigen::Vector2d pixel;
          ASSERT_TRUE(camera->Project(T_C_K * sim.board.CornerInBoard(col, row), &pixel));
          EXPECT_EQ(view.corners[cam][sim.board.Index(col, row)], pixel);
        }
      }
    }
  }
}

TEST(BoardRenderer, CornerOnAPixelCentreRendersPointSymmetric) {
  // Pixel (0,0) is the centre of the top-left pixel: a corner projected to (40, 30) sits on the
  // centre of pixel (40, 30), so the image is point-symmetric about that pixel (opposite squares
  // have the same colour) and the pixel itself is half dark, half light.
  const CheckerboardSpec board{5, 4, 0.05};
  const RenderCamera camera(Pinhole(80, 60, 100.0, 40.0, 30.0), /*oversample=*/1);
  const BoardRenderer renderer(board);
  const SensorModel sensor = Clean(DefaultVisibleSensor());
  const cv::Mat ideal = renderer.RenderIdeal(camera, FrontoParallel(board, 2, 1, 1.0), sensor);
  ASSERT_EQ(ideal.type(), CV_64F);
  const double mid = 0.5 * (sensor.dark_level + sensor.light_level);
  EXPECT_NEAR(ideal.at<double>(30, 40), mid, 1e-9);
  const int reach = 4;  // squares are 5 px here: stay inside the four squares around the corner
  for (int dv = -reach; dv <= reach; ++dv) {
    for (int du = -reach; du <= reach; ++du) {
      EXPECT_NEAR(ideal.at<double>(30 + dv, 40 + du), ideal.at<double>(30 - dv, 40 - du), 1e-9)
          << du << "," << dv;
    }
  }
  // Away from the edges the pixels are pure square colours; the edge pixels through the corner
  // are exactly half covered.
  // Up-left of corner (2, 1) is square (2, 1) (light, odd parity), up-right square (3, 1) (dark).
  EXPECT_NEAR(ideal.at<double>(28, 38), sensor.light_level, 1e-9);
  EXPECT_NEAR(ideal.at<double>(28, 42), sensor.dark_level, 1e-9);
  EXPECT_NEAR(ideal.at<double>(28, 40), mid, 1e-9);
  EXPECT_NEAR(ideal.at<double>(30, 38), mid, 1e-9);

  // A corner on a pixel boundary (40.5, 30) is symmetric about that boundary instead.
  const SE3d shifted = FrontoParallel(board, 2, 1, 1.0, 0.5 * 1.0 / 100.0);
  const cv::Mat ideal2 = renderer.RenderIdeal(camera, shifted, sensor);
  for (int dv = -reach; dv <= reach; ++dv) {
    for (int du = 0; du <= reach; ++du) {
      EXPECT_NEAR(ideal2.at<double>(30 + dv, 41 + du), ideal2.at<double>(30 - dv, 40 - du), 1e-9);
    }
  }
}

TEST(BoardRenderer, BlurredCornerStaysPointSymmetric) {
  // With PSF and oversampling (the full pipeline without noise) the symmetry must survive: the
  // blur is centred, and the averaging down by the oversampling keeps pixel centres in place.
  const CheckerboardSpec board{5, 4, 0.05};
  for (int oversample : {1, 3}) {
    const RenderCamera camera(Pinhole(80, 60, 100.0, 40.0, 30.0), oversample);
    const BoardRenderer renderer(board);
    SensorModel sensor = Clean(DefaultVisibleSensor());
    sensor.blur_sigma_px = 0.9;
    sensor.bit_depth = 16;  // fine quantisation
    std::mt19937_64 rng(1);
    const cv::Mat image =
        renderer.Render(camera, FrontoParallel(board, 2, 1, 1.0), sensor, {}, &rng);
    ASSERT_EQ(image.type(), CV_16U);
    for (int dv = -3; dv <= 3; ++dv) {
      for (int du = -3; du <= 3; ++du) {
        EXPECT_NEAR(image.at<uint16_t>(30 + dv, 40 + du), image.at<uint16_t>(30 - dv, 40 - du), 1)
            << "oversample " << oversample << " at " << du << "," << dv;
      }
    }
  }
}

TEST(BoardRenderer, AreaIntegrationIsExact) {
  // The exact area coverage gives the same pixel means whether a pixel is integrated directly
  // or as the mean of 3x3 finer pixels (a subsampling renderer would differ by ~1% of the
  // contrast along the edges).
  const CheckerboardSpec board{7, 5, 0.03};
  const CameraRig rig = DefaultSimulationRig(160);
  const RenderCamera coarse(rig.cameras[1], 1), fine(rig.cameras[1], 3);
  const BoardRenderer renderer(board);
  const SensorModel sensor = DefaultThermalSensor();
  const Eigen::Quaterniond q = ExpQuaternion(Eigen::Vector3d(0.4, -0.3, 0.7));
  const SE3d T_C_K(q, Eigen::Vector3d(-0.08, -0.05, 0.45));
  const cv::Mat a = renderer.RenderIdeal(coarse, T_C_K, sensor);
  cv::Mat b;
  cv::resize(renderer.RenderIdeal(fine, T_C_K, sensor), b, a.size(), 0, 0, cv::INTER_AREA);
  double max_difference = 0.0;
  for (int v = 0; v < a.rows; ++v) {
    for (int u = 0; u < a.cols; ++u) {
      max_difference = std::max(max_difference, std::abs(a.at<double>(v, u) - b.at<double>(v, u)));
    }
  }
  // Second-order effects of the perspective inside one pixel only: far below 0.1% of contrast.
  EXPECT_LT(max_difference, 1e-3 * sensor.square_contrast_counts);
}

TEST(BoardRenderer, NoiseAndColumnNoiseHaveTheRequestedSigma) {
  const CheckerboardSpec board{9, 6, 0.04};
  const CameraRig rig = DefaultSimulationRig(160);
  const RenderCamera camera(rig.cameras[1], 2);
  const BoardRenderer renderer(board);
  SensorModel sensor = Clean(DefaultThermalSensor());
  sensor.agc = false;  // raw counts, so that differences are in counts
  sensor.bit_depth = 16;
  const SE3d T_C_K = FrontoParallel(board, 4, 3, 0.5);
  const cv::Mat ideal = renderer.RenderIdeal(camera, T_C_K, sensor);
  std::mt19937_64 rng(7);
  const cv::Mat clean = BoardRenderer::ApplySensor(ideal, 2, sensor, {}, &rng);

  SensorModel noisy = sensor;
  noisy.noise_sigma = 6.0;
  const cv::Mat with_noise = BoardRenderer::ApplySensor(ideal, 2, noisy, {}, &rng);
  cv::Mat difference;
  cv::subtract(with_noise, clean, difference, cv::noArray(), CV_64F);
  cv::Scalar mean, stddev;
  cv::meanStdDev(difference, mean, stddev);
  // 19200 samples: the sample sigma is within 2% of the truth (5 standard errors).
  EXPECT_NEAR(mean[0], 0.0, 0.25);
  EXPECT_NEAR(stddev[0], std::sqrt(36.0 + 1.0 / 6.0), 0.03 * 6.0);  // + two roundings

  std::vector<double> offsets(camera.width());
  std::normal_distribution<double> gauss(0.0, 5.0);
  for (double& o : offsets) o = gauss(rng);
  const cv::Mat with_columns = BoardRenderer::ApplySensor(ideal, 2, sensor, offsets, &rng);
  cv::subtract(with_columns, clean, difference, cv::noArray(), CV_64F);
  for (int u = 0; u < difference.cols; ++u) {
    for (int v = 0; v < difference.rows; v += 17) {
      // Fixed pattern: the same offset down the whole column (up to rounding).
      EXPECT_NEAR(difference.at<double>(v, u), offsets[u], 1.0);
    }
  }
}

TEST(BoardRenderer, AutomaticGainStretchesThePercentiles) {
  const CheckerboardSpec board{9, 6, 0.04};
  const CameraRig rig = DefaultSimulationRig(160);
  const RenderCamera camera(rig.cameras[1], 2);
  const BoardRenderer renderer(board);
  for (int bits : {8, 16}) {
    SensorModel sensor = DefaultThermalSensor();
    sensor.bit_depth = bits;
    std::mt19937_64 rng(3);
    const cv::Mat image =
        renderer.Render(camera, FrontoParallel(board, 4, 3, 0.6), sensor, {}, &rng);
    ASSERT_EQ(image.depth(), bits == 8 ? CV_8U : CV_16U);
    cv::Mat values;
    image.reshape(1, 1).convertTo(values, CV_64F);
    cv::sort(values, values, cv::SORT_ASCENDING);
    const double max_value = bits == 8 ? 255.0 : 65535.0;
    const auto percentile = [&](double p) {
      return values.at<double>(0, static_cast<int>(std::lround(p / 100.0 * (values.cols - 1))));
    };
    // [0.5%, 99.5%] -> [3%, 97%] of the range (the documented headroom).
    EXPECT_NEAR(percentile(0.5), 0.03 * max_value, 0.01 * max_value);
    EXPECT_NEAR(percentile(99.5), 0.97 * max_value, 0.01 * max_value);
  }
}

TEST(BoardRenderer, RawSixteenBitKeepsTheCounts) {
  const CheckerboardSpec board{9, 6, 0.04};
  const CameraRig rig = DefaultSimulationRig(160);
  const RenderCamera camera(rig.cameras[1], 1);
  const BoardRenderer renderer(board);
  SensorModel sensor = Clean(DefaultThermalSensor());
  sensor.agc = false;
  sensor.bit_depth = 16;
  sensor.heating_unevenness = 0.0;
  std::mt19937_64 rng(3);
  const SE3d T_C_K = FrontoParallel(board, 4, 3, 0.8);
  const cv::Mat image = renderer.Render(camera, T_C_K, sensor, {}, &rng);
  // The image corner sees the background; square centres see the board's two materials.
  EXPECT_NEAR(image.at<uint16_t>(2, 2), sensor.ambient_counts, 0.1 * sensor.square_contrast_counts);
  const std::vector<Eigen::Vector2d> corners = ProjectBoardCorners(camera, T_C_K, board);
  // Square between corners (4,3) and (5,4): parity of 4 + 3 is odd, a light (warm) square.
  const Eigen::Vector2d light = 0.5 * (corners[board.Index(4, 3)] + corners[board.Index(5, 4)]);
  const Eigen::Vector2d dark = 0.5 * (corners[board.Index(3, 3)] + corners[board.Index(4, 4)]);
  const double warm = image.at<uint16_t>(std::lround(light.y()), std::lround(light.x()));
  const double cold = image.at<uint16_t>(std::lround(dark.y()), std::lround(dark.x()));
  EXPECT_NEAR(warm - cold, sensor.square_contrast_counts, 1.0);
  EXPECT_NEAR(cold, sensor.ambient_counts + sensor.board_heat_counts, 1.0);
}

TEST(BoardRenderer, PolarityHeatingAndVignetting) {
  const CheckerboardSpec board{9, 6, 0.04};
  const double s = board.square_size;
  const CameraRig rig = DefaultSimulationRig(160);
  const RenderCamera camera(rig.cameras[1], 1);
  const BoardRenderer renderer(board);
  const SE3d T_C_K = FrontoParallel(board, 4, 3, 0.55);
  // Square (i, j) spans x in [(i-1) s, i s], y in [(j-1) s, j s]; (i + j) even = dark.
  const auto square_value = [&](const cv::Mat& image, int i, int j) {
    Eigen::Vector2d p;
    EXPECT_TRUE(camera.Project(T_C_K * Eigen::Vector3d((i - 0.5) * s, (j - 0.5) * s, 0.0), &p));
    return image.at<double>(std::lround(p.y()), std::lround(p.x()));
  };
  SensorModel sensor = Clean(DefaultThermalSensor());
  sensor.heating_unevenness = 0.0;
  const cv::Mat normal = renderer.RenderIdeal(camera, T_C_K, sensor);
  EXPECT_LT(square_value(normal, 4, 4), square_value(normal, 4, 3));  // dark looks dark
  sensor.inverted_polarity = true;
  const cv::Mat inverted = renderer.RenderIdeal(camera, T_C_K, sensor);
  EXPECT_GT(square_value(inverted, 4, 4), square_value(inverted, 4, 3));  // dark looks bright

  // Uneven heating: a Gaussian heat spot on the board's centre, heat = (1 - u) + u exp(-r^2 /
  // (2 R^2)) with R = heating_radius * half-diagonal; it scales both materials' excess.
  sensor.inverted_polarity = false;
  sensor.heating_unevenness = 0.8;
  sensor.heating_radius = 0.4;
  const cv::Mat uneven = renderer.RenderIdeal(camera, T_C_K, sensor);
  const Eigen::Vector2d heat_centre(4.0 * s, 2.5 * s);
  const double radius = sensor.heating_radius * 0.5 * s * std::hypot(10.0, 7.0);
  const auto expected = [&](int i, int j) {
    const double r2 = (Eigen::Vector2d((i - 0.5) * s, (j - 0.5) * s) - heat_centre).squaredNorm();
    const double heat = 0.2 + 0.8 * std::exp(-r2 / (2.0 * radius * radius));
    const bool dark = (i + j) % 2 == 0;
    return sensor.ambient_counts +
           heat * (sensor.board_heat_counts + (dark ? 0.0 : sensor.square_contrast_counts));
  };
  for (const auto& [i, j] :
       std::vector<std::pair<int, int>>{{4, 3}, {5, 3}, {0, 0}, {1, 0}, {9, 6}}) {
    EXPECT_NEAR(square_value(uneven, i, j), expected(i, j), 0.5) << i << "," << j;
  }
  const double centre_contrast = square_value(uneven, 4, 3) - square_value(uneven, 5, 3);
  const double corner_contrast = square_value(uneven, 1, 0) - square_value(uneven, 0, 0);
  EXPECT_LT(corner_contrast, 0.5 * centre_contrast);

  // Vignetting: a uniform scene (the camera sees only the board's inside) falls off by the
  // requested fraction at the image corner.
  SensorModel visible = Clean(DefaultVisibleSensor());
  visible.vignetting = 0.3;
  visible.bit_depth = 16;
  visible.blur_sigma_px = 0.0;
  cv::Mat flat(camera.height(), camera.width(), CV_64F, cv::Scalar(200.0));
  std::mt19937_64 rng(1);
  const cv::Mat vignetted = BoardRenderer::ApplySensor(flat, 1, visible, {}, &rng);
  EXPECT_NEAR(vignetted.at<uint16_t>(60, 80) / 257.0, 200.0, 1.0);
  EXPECT_NEAR(vignetted.at<uint16_t>(0, 0) / 257.0, 200.0 * 0.7, 1.0);
}

TEST(BoardRenderer, WritesACompleteSetWithTruth) {
  const std::filesystem::path dir = testing::ScratchDir("set");
  CalibrationSetSimulation sim;
  sim.rig = DefaultSimulationRig(80);
  sim.board = {7, 4, 0.05};
  sim.sensors = {DefaultVisibleSensor(), DefaultThermalSensor()};
  sim.sensors[1].inverted_polarity = true;
  sim.sensors[1].bit_depth = 16;
  sim.num_pairs = 3;
  sim.seed = 11;
  const std::vector<SimulatedView> views = WriteSimulatedCalibrationSet(sim, dir);
  ASSERT_EQ(views.size(), 3u);
  for (const SimulatedView& view : views) {
    const cv::Mat visible =
        cv::imread((dir / "visible" / (view.stem + ".png")).string(), cv::IMREAD_UNCHANGED);
    const cv::Mat thermal =
        cv::imread((dir / "thermal" / (view.stem + ".png")).string(), cv::IMREAD_UNCHANGED);
    EXPECT_EQ(visible.type(), CV_8U);
    EXPECT_EQ(visible.size(), cv::Size(640, 480));
    EXPECT_EQ(thermal.type(), CV_16U);
    EXPECT_EQ(thermal.size(), cv::Size(80, 60));
  }
  const CheckerboardSpec board = io::ReadBoard(dir / "board.yaml");
  EXPECT_EQ(board.cols, 7);
  EXPECT_EQ(board.rows, 4);
  EXPECT_DOUBLE_EQ(board.square_size, 0.05);
  const io::Camchain camchain = io::ReadCamchain(dir / "truth" / "camchain.yaml");
  ASSERT_EQ(camchain.rig.cameras.size(), 2u);
  EXPECT_LT((camchain.rig.cameras[1].params - sim.rig.cameras[1].params).norm(), 1e-12);
  EXPECT_LT((camchain.rig.T_Ci_C0[1].Matrix() - sim.rig.T_Ci_C0[1].Matrix()).norm(), 1e-9);

  io::CsvReader poses(dir / "truth" / "poses.csv",
                      {"stem", "p_x", "p_y", "p_z", "q_w", "q_x", "q_y", "q_z"}, "");
  int num_poses = 0;
  while (poses.Next()) {
    const io::CsvRow& row = poses.row();
    const SimulatedView& view = views.at(num_poses++);
    EXPECT_EQ(row.Text(0), view.stem);
    for (int k = 0; k < 3; ++k) EXPECT_EQ(row.Double(1 + k), view.T_C0_K.translation()[k]);
    EXPECT_EQ(row.Double(4), view.T_C0_K.rotation().w());
  }
  EXPECT_EQ(num_poses, 3);

  io::CsvReader corners(dir / "truth" / "corners.csv",
                        {"stem", "camera", "col", "row", "u", "v", "in_image"}, "");
  int num_corners = 0;
  while (corners.Next()) {
    const io::CsvRow& row = corners.row();
    const auto it = std::find_if(views.begin(), views.end(),
                                 [&](const SimulatedView& v) { return v.stem == row.Text(0); });
    ASSERT_NE(it, views.end());
    const int cam = static_cast<int>(row.Int64(1));
    const int index = board.Index(static_cast<int>(row.Int64(2)), static_cast<int>(row.Int64(3)));
    // Written exactly (shortest round-trip text).
    EXPECT_EQ(row.Double(4), it->corners[cam][index].x());
    EXPECT_EQ(row.Double(5), it->corners[cam][index].y());
    EXPECT_EQ(row.Int64(6), 1);
    ++num_corners;
  }
  EXPECT_EQ(num_corners, 3 * 2 * board.NumCorners());

  // Same seed, same bytes.
  const std::filesystem::path again = testing::ScratchDir("again");
  WriteSimulatedCalibrationSet(sim, again);
  for (const SimulatedView& view : views) {
    for (const char* folder : {"visible", "thermal"}) {
      std::ifstream a(dir / folder / (view.stem + ".png"), std::ios::binary);
      std::ifstream b(again / folder / (view.stem + ".png"), std::ios::binary);
      const std::string bytes_a((std::istreambuf_iterator<char>(a)), {});
      const std::string bytes_b((std::istreambuf_iterator<char>(b)), {});
      EXPECT_EQ(bytes_a, bytes_b) << folder << "/" << view.stem;
    }
  }
}

TEST(BoardRenderer, InvalidOptionsWriteNothing) {
  const std::filesystem::path dir = testing::ScratchDir("invalid") / "SET";
  CalibrationSetSimulation sim;
  sim.rig = DefaultSimulationRig(160);
  sim.board = {9, 6, 0.04};
  sim.sensors = {DefaultVisibleSensor(), DefaultThermalSensor()};
  sim.num_pairs = 0;
  EXPECT_THROW(WriteSimulatedCalibrationSet(sim, dir), std::invalid_argument);
  sim.num_pairs = 2;
  sim.sensors[1].bit_depth = 12;
  EXPECT_THROW(WriteSimulatedCalibrationSet(sim, dir), std::invalid_argument);
  sim.sensors[1].bit_depth = 8;
  sim.board.cols = 1;
  EXPECT_THROW(WriteSimulatedCalibrationSet(sim, dir), std::invalid_argument);
  sim.board.cols = 9;
  sim.poses.max_distance = 0.05;  // a board this close cannot be in view
  sim.poses.min_distance = 0.04;
  sim.poses.max_attempts_per_view = 200;
  EXPECT_THROW(WriteSimulatedCalibrationSet(sim, dir), std::invalid_argument);
  EXPECT_FALSE(std::filesystem::exists(dir));
}

}  // namespace
}  // namespace dualspec::calib
