// Board detection on rendered sets with ground truth (calib/render): detection rates of boards
// fully in view, corner bias and RMS against the exact projections, honesty of the per-corner
// sigma, comparison with OpenCV's corners, the corner order across cameras and polarities, and
// bad input. The figures printed here are the ones in docs/detection.md.
//
// Tolerances: a mean error (bias) must stay within 4 standard errors of the mean (RMS / sqrt(N))
// plus the renderer's own floor, measured with almost no noise (0.0015 px visible, 0.003 px
// thermal: second-order effects of the rendering and of the model's pixel quadrature); the RMS
// must match the predicted sigma within 30% (measured: within 10%) and meet the targets.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <mutex>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <thread>

#include "calib/detect/checkerboard_detector.h"
#include "calib/detect/image_set.h"
#include "calib/render/board_renderer.h"
#include "tests/test_support.h"

namespace dualspec::calib {
namespace {

constexpr double kVisibleFloorPx = 0.0015;
constexpr double kThermalFloorPx = 0.003;

// Error statistics of corners against the truth.
struct Stats {
  int n = 0;
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  double squares = 0.0;
  double predicted_squares = 0.0;
  double outward = 0.0;  // error along the direction from the board's centre to the corner
  double radial = 0.0;   // error along the direction from the principal point to the corner

  void Add(const Eigen::Vector2d& error, double sigma, const Eigen::Vector2d& outward_direction,
           const Eigen::Vector2d& radial_direction) {
    ++n;
    radial += error.dot(radial_direction);
    sum += error;
    squares += error.squaredNorm();
    predicted_squares += sigma * sigma;
    outward += error.dot(outward_direction);
  }
  Eigen::Vector2d Bias() const { return n ? Eigen::Vector2d(sum / n) : Eigen::Vector2d::Zero(); }
  double Rms() const { return n ? std::sqrt(squares / (2.0 * n)) : 0.0; }  // per axis
  double PredictedRms() const { return n ? std::sqrt(predicted_squares / n) : 0.0; }
  double OutwardBias() const { return n ? outward / n : 0.0; }
  double RadialBias() const { return n ? radial / n : 0.0; }
  double StandardError() const { return n ? Rms() / std::sqrt(static_cast<double>(n)) : 0.0; }
};

// The largest of the mean error components and the outward and radial biases.
double Systematic(const Stats& s) {
  return std::max({std::abs(s.Bias().x()), std::abs(s.Bias().y()), std::abs(s.OutwardBias()),
                   std::abs(s.RadialBias())});
}

void AddErrors(const std::vector<Eigen::Vector2d>& corners, const std::vector<double>& sigma,
               const std::vector<Eigen::Vector2d>& truth, const Eigen::Vector2d& principal_point,
               Stats* stats) {
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  for (const Eigen::Vector2d& t : truth) centre += t;
  centre /= static_cast<double>(truth.size());
  for (size_t k = 0; k < truth.size(); ++k) {
    stats->Add(corners[k] - truth[k], sigma.empty() ? 0.0 : sigma[k],
               (truth[k] - centre).normalized(), (truth[k] - principal_point).normalized());
  }
}

double MaxError(const std::vector<Eigen::Vector2d>& a, const std::vector<Eigen::Vector2d>& b) {
  double worst = 0.0;
  for (size_t k = 0; k < a.size(); ++k) worst = std::max(worst, (a[k] - b[k]).norm());
  return worst;
}

// ---------------------------------------------------------------------------------------------
// Rendered sets, shared by the tests of this file.

struct SetSpec {
  int thermal_width = 160;
  CheckerboardSpec board;
  SensorModel thermal = DefaultThermalSensor();
  Polarity thermal_polarity = Polarity::kNormal;
  bool with_visible = true;  // false: thermal images only, rendered and detected in memory
  int views = 40;
  uint64_t seed = 1;
};

struct RenderedSet {
  SetSpec spec;
  CalibrationSetSimulation sim;
  std::vector<SimulatedView> views;
  std::filesystem::path dir;                   // written sets only
  std::vector<cv::Mat> images;                 // in-memory sets only (thermal)
  std::vector<BoardObservation> observations;  // in view order, visible before thermal
  double detect_seconds = 0.0;

  int camera_index(int camera) const { return spec.with_visible ? camera : 0; }
  const BoardObservation* Find(const std::string& stem, int camera) const {
    for (const BoardObservation& o : observations) {
      if (o.stem == stem && o.camera == camera) return &o;
    }
    return nullptr;
  }
};

CalibrationSetSimulation Simulation(const SetSpec& spec) {
  CalibrationSetSimulation sim;
  sim.rig = DefaultSimulationRig(spec.thermal_width);
  sim.board = spec.board;
  sim.sensors = {DefaultVisibleSensor(), spec.thermal};
  sim.num_pairs = spec.views;
  sim.seed = spec.seed;
  if (!spec.with_visible) {  // a rig of the thermal camera alone
    sim.rig.names = {"cam0"};
    sim.rig.cameras = {sim.rig.cameras[1]};
    sim.rig.T_Ci_C0 = {SE3d::Identity()};
    sim.sensors = {spec.thermal};
  }
  return sim;
}

RenderedSet Render(const std::string& name, const SetSpec& spec) {
  RenderedSet set;
  set.spec = spec;
  set.sim = Simulation(spec);
  ImageSetDetectionOptions detection;
  detection.camera[1].polarity = spec.thermal_polarity;
  detection.progress = [](const DetectionProgress&) {};  // quiet
  const auto start = std::chrono::steady_clock::now();
  if (spec.with_visible) {
    // Per test: ctest runs tests as parallel processes that may render the same set.
    set.dir =
        std::filesystem::path(DUALSPEC_BINARY_DIR) / "test_scratch" / "checkerboard_detector" /
        (std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()) + "." + name);
    std::filesystem::remove_all(set.dir);
    set.views = WriteSimulatedCalibrationSet(set.sim, set.dir);
    const auto rendered = std::chrono::steady_clock::now();
    set.observations = DetectImageSet(ListImageSet(set.dir), detection);
    set.detect_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - rendered).count();
  } else {
    set.views = SampleViews(set.sim);
    const RenderCamera camera(set.sim.rig.cameras[0], AutoOversample(spec.thermal));
    const BoardRenderer renderer(spec.board);
    set.images.resize(set.views.size());
    set.observations.resize(set.views.size());
    std::atomic<size_t> next{0};
    const auto worker = [&]() {
      for (size_t i = next++; i < set.views.size(); i = next++) {
        std::mt19937_64 rng(spec.seed * 1000 + i);
        set.images[i] = renderer.Render(camera, set.views[i].T_C0_K, spec.thermal, {}, &rng);
        DetectorOptions options = detection.camera[1];
        set.observations[i] = DetectCheckerboard(ToGray(set.images[i]).gray, spec.board, options);
        set.observations[i].stem = set.views[i].stem;
        set.observations[i].camera = 1;
      }
    };
    std::thread helper(worker);
    worker();
    helper.join();
    set.detect_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  return set;
}

const RenderedSet& GetSet(const std::string& name) {
  static std::map<std::string, RenderedSet> cache;
  static std::mutex mutex;
  std::lock_guard<std::mutex> lock(mutex);
  auto it = cache.find(name);
  if (it != cache.end()) return it->second;
  SetSpec spec;
  if (name == "visible+thermal160") {
    spec.board = {9, 6, 0.04};  // 9 + 6 odd: the colours fix the order
    spec.seed = 101;
  } else if (name == "visible+thermal80-inverted") {
    spec.thermal_width = 80;
    spec.board = {7, 4, 0.05};
    spec.thermal.inverted_polarity = true;
    spec.thermal_polarity = Polarity::kInverted;
    spec.seed = 202;
  } else if (name == "visible+thermal160-symmetric") {
    spec.board = {8, 6, 0.04};  // looks the same after a half turn
    spec.seed = 303;
  } else if (name == "thermal160-16bit-raw") {
    spec.board = {9, 6, 0.04};
    spec.with_visible = false;
    spec.thermal.bit_depth = 16;
    spec.thermal.agc = false;  // raw counts: ~7000..7150 of 65535
    spec.seed = 404;
  } else if (name == "thermal160-uneven-heating") {
    spec.board = {9, 6, 0.04};
    spec.with_visible = false;
    spec.thermal.heating_unevenness = 0.85;
    spec.thermal.heating_radius = 0.45;
    spec.seed = 505;
  } else {
    ADD_FAILURE() << "unknown set " << name;
  }
  return cache.emplace(name, Render(name, spec)).first->second;
}

struct CameraEvaluation {
  int in_view = 0;
  int found_in_view = 0;
  int found = 0;
  int order_as_truth = 0;
  int order_turned = 0;  // matches the truth after RotatedCornerOrder180
  int order_other = 0;
  int ambiguous = 0;
  int from_assumed_polarity = 0;
  Stats stats;  // ours, against the truth in the truth's order
  std::vector<std::string> misses;
};

CameraEvaluation Evaluate(const RenderedSet& set, int camera) {
  CameraEvaluation e;
  const int cam = set.camera_index(camera);
  for (const SimulatedView& view : set.views) {
    const BoardObservation* obs = set.Find(view.stem, camera);
    if (!obs) {
      ADD_FAILURE() << "no observation for " << view.stem << " camera " << camera;
      continue;
    }
    const bool in_view = view.fully_in_view[cam];
    e.in_view += in_view;
    if (!obs->found) {
      if (in_view) e.misses.push_back(view.stem + ": " + obs->reason);
      continue;
    }
    ++e.found;
    e.found_in_view += in_view;
    e.ambiguous += obs->ambiguous_180;
    e.from_assumed_polarity += obs->order_from_assumed_polarity;
    const std::vector<Eigen::Vector2d>& truth = view.corners[cam];
    const Eigen::Vector2d pp = set.sim.rig.cameras[cam].params.segment<2>(2);
    EXPECT_EQ(obs->corners.size(), truth.size());
    EXPECT_EQ(obs->corner_sigma_px.size(), truth.size());
    if (MaxError(obs->corners, truth) < 1.0) {
      ++e.order_as_truth;
      AddErrors(obs->corners, obs->corner_sigma_px, truth, pp, &e.stats);
    } else if (MaxError(RotatedCornerOrder180(obs->corners), truth) < 1.0) {
      ++e.order_turned;
      std::vector<double> sigma(obs->corner_sigma_px.rbegin(), obs->corner_sigma_px.rend());
      AddErrors(RotatedCornerOrder180(obs->corners), sigma, truth, pp, &e.stats);
    } else {
      ++e.order_other;
    }
  }
  return e;
}

void Print(const std::string& name, int camera, const CameraEvaluation& e, double seconds) {
  std::printf(
      "[%s cam%d] found %d/%d fully in view (%d found overall), order as truth %d, turned %d, "
      "other %d, ambiguous %d; corners %d: bias (%+.4f, %+.4f) px, outward %+.4f px, radial "
      "%+.4f px, RMS %.4f px/axis, predicted %.4f; %.1f s detection for the set\n",
      name.c_str(), camera, e.found_in_view, e.in_view, e.found, e.order_as_truth, e.order_turned,
      e.order_other, e.ambiguous, e.stats.n, e.stats.Bias().x(), e.stats.Bias().y(),
      e.stats.OutwardBias(), e.stats.RadialBias(), e.stats.Rms(), e.stats.PredictedRms(), seconds);
  for (const std::string& miss : e.misses) std::printf("    missed %s\n", miss.c_str());
}

// Detection rate, bias and RMS of one camera of a set.
void ExpectAccurate(const CameraEvaluation& e, double floor_px, double max_rms_px) {
  ASSERT_GT(e.in_view, 0);
  EXPECT_GE(e.found_in_view, 0.98 * e.in_view);
  ASSERT_GT(e.stats.n, 100);
  const double tolerance = 4.0 * e.stats.StandardError() + floor_px;
  EXPECT_LT(std::abs(e.stats.Bias().x()), tolerance);
  EXPECT_LT(std::abs(e.stats.Bias().y()), tolerance);
  EXPECT_LT(std::abs(e.stats.OutwardBias()), tolerance);
  EXPECT_LT(std::abs(e.stats.RadialBias()), tolerance);
  EXPECT_LT(e.stats.Rms(), max_rms_px);
  // The reported sigma is honest.
  EXPECT_LT(e.stats.Rms(), 1.3 * e.stats.PredictedRms());
  EXPECT_GT(e.stats.Rms(), 0.7 * e.stats.PredictedRms());
}

// ---------------------------------------------------------------------------------------------

TEST(CheckerboardDetector, VisibleAndThermal160) {
  const RenderedSet& set = GetSet("visible+thermal160");
  for (int camera = 0; camera < 2; ++camera) {
    const CameraEvaluation e = Evaluate(set, camera);
    Print("visible+thermal160", camera, e, set.detect_seconds);
    // Measured: visible RMS 0.005 px, thermal 0.032 px (target: a few hundredths).
    ExpectAccurate(e, camera == 0 ? kVisibleFloorPx : kThermalFloorPx, camera == 0 ? 0.012 : 0.05);
    // Non-symmetric board, polarities given: the order is the board's in both cameras.
    EXPECT_EQ(e.order_as_truth, e.found);
    EXPECT_EQ(e.ambiguous, 0);
  }
}

TEST(CheckerboardDetector, VisibleAndInvertedThermal80) {
  const RenderedSet& set = GetSet("visible+thermal80-inverted");
  for (int camera = 0; camera < 2; ++camera) {
    const CameraEvaluation e = Evaluate(set, camera);
    Print("visible+thermal80-inverted", camera, e, set.detect_seconds);
    // Measured: thermal RMS 0.065 px on 80x60 (squares of 4 to 8 pixels).
    ExpectAccurate(e, camera == 0 ? kVisibleFloorPx : kThermalFloorPx, camera == 0 ? 0.012 : 0.10);
    EXPECT_EQ(e.order_as_truth, e.found);
    EXPECT_EQ(e.ambiguous, 0);
  }
}

TEST(CheckerboardDetector, UnknownPolarityTurnsAllViewsOfTheCameraTogether) {
  // The inverted thermal images again, but the polarity not given: the order assumes normal
  // polarity, so every view of the camera comes out turned by 180 degrees, and says so.
  const RenderedSet& set = GetSet("visible+thermal80-inverted");
  DetectorOptions options;
  options.polarity = Polarity::kAuto;
  int found = 0, turned = 0, flagged = 0;
  for (size_t i = 0; i < set.views.size() && i < 12; ++i) {
    const BoardObservation obs = DetectCheckerboardInFile(
        set.dir / "thermal" / (set.views[i].stem + ".png"), set.spec.board, 1, options);
    if (!obs.found) continue;
    ++found;
    turned += MaxError(RotatedCornerOrder180(obs.corners), set.views[i].corners[1]) < 1.0;
    flagged += obs.ambiguous_180 && obs.order_from_assumed_polarity;
  }
  EXPECT_GE(found, 11);
  EXPECT_EQ(turned, found);
  EXPECT_EQ(flagged, found);
}

TEST(CheckerboardDetector, SymmetricBoardIsFlaggedAndEitherOrderIsOffered) {
  const RenderedSet& set = GetSet("visible+thermal160-symmetric");
  for (int camera = 0; camera < 2; ++camera) {
    const CameraEvaluation e = Evaluate(set, camera);
    Print("visible+thermal160-symmetric", camera, e, set.detect_seconds);
    ExpectAccurate(e, camera == 0 ? kVisibleFloorPx : kThermalFloorPx, camera == 0 ? 0.012 : 0.05);
    // Detection cannot tell the two orders apart: each view is one of them, and flagged.
    EXPECT_EQ(e.order_as_truth + e.order_turned, e.found);
    EXPECT_EQ(e.order_other, 0);
    EXPECT_EQ(e.ambiguous, e.found);
    EXPECT_EQ(e.from_assumed_polarity, 0);
  }
}

TEST(CheckerboardDetector, SixteenBitRawThermal) {
  const RenderedSet& set = GetSet("thermal160-16bit-raw");
  const CameraEvaluation e = Evaluate(set, 1);
  Print("thermal160-16bit-raw", 1, e, set.detect_seconds);
  ExpectAccurate(e, kThermalFloorPx, 0.05);
  EXPECT_EQ(e.order_as_truth, e.found);
}

TEST(CheckerboardDetector, UnevenlyHeatedBoard) {
  const RenderedSet& set = GetSet("thermal160-uneven-heating");
  const CameraEvaluation e = Evaluate(set, 1);
  Print("thermal160-uneven-heating", 1, e, set.detect_seconds);
  // Contrast falls to ~20% at the board's corners: larger errors there, still unbiased.
  ExpectAccurate(e, kThermalFloorPx, 0.08);
  EXPECT_EQ(e.order_as_truth, e.found);
}

// OpenCV's corners on the same images: findChessboardCornersSB's own (on the upsampled or
// binarised copy, mapped back) and cv::cornerSubPix on the original 8-bit image.
TEST(CheckerboardDetector, ComparisonWithOpenCv) {
  struct Row {
    std::string set;
    int camera;
  };
  const std::vector<Row> rows = {{"visible+thermal160", 0},
                                 {"visible+thermal160", 1},
                                 {"visible+thermal80-inverted", 1},
                                 {"thermal160-uneven-heating", 1}};
  std::printf("%-28s %-4s %7s | %-18s %7s %8s %8s | %-18s %7s %8s %8s | %-18s %7s %8s %8s\n", "set",
              "cam", "corners", "ours bias", "RMS", "outward", "radial", "SB bias", "RMS",
              "outward", "radial", "cornerSubPix bias", "RMS", "outward", "radial");
  for (const Row& row : rows) {
    const RenderedSet& set = GetSet(row.set);
    const int cam = set.camera_index(row.camera);
    DetectorOptions options;
    options.polarity = row.camera == 0 ? Polarity::kNormal : set.spec.thermal_polarity;
    Stats ours, sb, subpix;
    for (size_t i = 0; i < set.views.size() && i < 16; ++i) {
      const cv::Mat gray =
          set.spec.with_visible
              ? LoadGrayImage(set.dir / CameraFolder(row.camera) / (set.views[i].stem + ".png"))
                    .gray
              : ToGray(set.images[i]).gray;
      DetectionDetails details;
      const BoardObservation obs = DetectCheckerboard(gray, set.spec.board, options, &details);
      if (!obs.found) continue;
      const std::vector<Eigen::Vector2d>& truth = set.views[i].corners[cam];
      const Eigen::Vector2d pp = set.sim.rig.cameras[cam].params.segment<2>(2);
      ASSERT_LT(MaxError(obs.corners, truth), 1.0);
      AddErrors(obs.corners, obs.corner_sigma_px, truth, pp, &ours);
      AddErrors(details.detector_corners, {}, truth, pp, &sb);
      // cornerSubPix as usually called: from the detector's corners, half-window up to 5 px and
      // at most 40% of the distance to the next corner.
      std::vector<cv::Point2f> points;
      double spacing = 1e9;
      for (int r = 0; r < set.spec.board.rows; ++r) {
        for (int c = 0; c + 1 < set.spec.board.cols; ++c) {
          spacing = std::min(spacing, (details.detector_corners[set.spec.board.Index(c + 1, r)] -
                                       details.detector_corners[set.spec.board.Index(c, r)])
                                          .norm());
        }
      }
      for (const Eigen::Vector2d& c : details.detector_corners) points.emplace_back(c.x(), c.y());
      const int half = std::clamp(static_cast<int>(0.4 * spacing), 2, 5);
      cv::cornerSubPix(StretchTo8Bit(gray), points, cv::Size(half, half), cv::Size(-1, -1),
                       cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-4));
      std::vector<Eigen::Vector2d> refined;
      for (const cv::Point2f& p : points) refined.emplace_back(p.x, p.y);
      AddErrors(refined, {}, truth, pp, &subpix);
    }
    const auto cell = [](const Stats& s) {
      char text[96];
      std::snprintf(text, sizeof(text), "(%+.4f, %+.4f) %7.4f %+8.4f %+8.4f", s.Bias().x(),
                    s.Bias().y(), s.Rms(), s.OutwardBias(), s.RadialBias());
      return std::string(text);
    };
    std::printf("%-28s %-4d %7d | %s | %s | %s\n", row.set.c_str(), row.camera, ours.n,
                cell(ours).c_str(), cell(sb).c_str(), cell(subpix).c_str());
    ASSERT_GT(ours.n, 200);
    // Measured: our RMS is 3 to 15 times smaller than OpenCV's on 640x480 and 160x120, 1.2 to
    // 2.5 times on 80x60, where SB's corners on the binarised copy are good but biased; on the
    // thermal images OpenCV's systematic errors (mean or outward) are 5 to 30 times ours.
    EXPECT_LT(ours.Rms(), 0.85 * sb.Rms());
    EXPECT_LT(ours.Rms(), 0.5 * subpix.Rms());
    if (row.camera == 1) {
      EXPECT_LT(Systematic(ours), 0.5 * std::max(Systematic(sb), Systematic(subpix)));
    }
  }
}

TEST(CheckerboardDetector, CanonicalOrderFromAnyDetectorOrder) {
  // Whatever order a detector returns (either direction along rows and columns), the canonical
  // order is the board's: right-handed, and the dark square at the origin for the given polarity.
  const CheckerboardSpec board{9, 6, 0.04};
  const CameraRig rig = DefaultSimulationRig(160);
  const RenderCamera camera(rig.cameras[1], 2);
  const BoardRenderer renderer(board);
  const Eigen::Quaterniond q = ExpQuaternion(Eigen::Vector3d(0.3, -0.2, 2.5));  // turned 145 deg
  const SE3d T_C_K(q, q * Eigen::Vector3d(-0.16, -0.1, 0.0) + Eigen::Vector3d(0, 0, 0.9));
  const std::vector<Eigen::Vector2d> truth = ProjectBoardCorners(camera, T_C_K, board);
  for (bool inverted : {false, true}) {
    SensorModel sensor = DefaultThermalSensor();
    sensor.inverted_polarity = inverted;
    std::mt19937_64 rng(5);
    const cv::Mat gray = ToGray(renderer.Render(camera, T_C_K, sensor, {}, &rng)).gray;
    for (int kind = 0; kind < 4; ++kind) {
      std::vector<Eigen::Vector2d> shuffled(truth.size());
      for (int r = 0; r < board.rows; ++r) {
        for (int c = 0; c < board.cols; ++c) {
          const int cc = (kind & 1) ? board.cols - 1 - c : c;
          const int rr = (kind & 2) ? board.rows - 1 - r : r;
          shuffled[board.Index(c, r)] = truth[board.Index(cc, rr)];
        }
      }
      CornerOrder order;
      std::vector<Eigen::Vector2d> corners = shuffled;
      ASSERT_TRUE(CanonicalizeCornerOrder(
          gray, board, inverted ? Polarity::kInverted : Polarity::kNormal, &corners, &order));
      EXPECT_EQ(corners, truth) << "inverted " << inverted << " kind " << kind;
      EXPECT_FALSE(order.ambiguous_180);
      EXPECT_EQ(order.dark_squares_look_dark, !inverted);
      // Polarity not given: normal assumed, and said so.
      corners = shuffled;
      ASSERT_TRUE(CanonicalizeCornerOrder(gray, board, Polarity::kAuto, &corners, &order));
      EXPECT_EQ(corners, inverted ? RotatedCornerOrder180(truth) : truth);
      EXPECT_TRUE(order.ambiguous_180);
      EXPECT_TRUE(order.order_from_assumed_polarity);
    }
  }
}

TEST(CheckerboardDetector, RotatedOrderHelpers) {
  const CheckerboardSpec board{4, 3, 0.1};
  BoardObservation obs;
  for (int r = 0; r < board.rows; ++r) {
    for (int c = 0; c < board.cols; ++c) {
      obs.corners.emplace_back(10.0 * c, 10.0 * r);
      obs.corner_sigma_px.push_back(0.01 * board.Index(c, r));
    }
  }
  const std::vector<Eigen::Vector2d> turned = RotatedCornerOrder180(obs.corners);
  for (int r = 0; r < board.rows; ++r) {
    for (int c = 0; c < board.cols; ++c) {
      EXPECT_EQ(turned[board.Index(c, r)],
                obs.corners[board.Index(board.cols - 1 - c, board.rows - 1 - r)]);
    }
  }
  BoardObservation copy = obs;
  RotateCornerOrder180(&copy);
  EXPECT_EQ(copy.corners, turned);
  EXPECT_DOUBLE_EQ(copy.corner_sigma_px.front(), obs.corner_sigma_px.back());
  RotateCornerOrder180(&copy);
  EXPECT_EQ(copy.corners, obs.corners);
}

TEST(CheckerboardDetector, BadInputGivesAReasonAndNoCrash) {
  const std::filesystem::path dir = testing::ScratchDir("bad");
  const CheckerboardSpec board{9, 6, 0.04};
  const auto write = [&](const std::string& name, const std::string& bytes) {
    std::ofstream(dir / name, std::ios::binary) << bytes;
    return dir / name;
  };
  // A valid PNG to cut short.
  std::vector<uchar> png;
  cv::imencode(".png", cv::Mat(120, 160, CV_8U, cv::Scalar(90)), png);
  // A JPEG cut short: OpenCV decodes it (the missing rows grey), so it is told by its end.
  std::vector<uchar> jpg;
  cv::Mat texture(120, 160, CV_8U);
  cv::randu(texture, 0, 255);
  cv::imencode(".jpg", texture, jpg);
  {
    const std::filesystem::path whole = dir / "whole.jpg";
    std::ofstream(whole, std::ios::binary) << std::string(jpg.begin(), jpg.end());
    int64_t width = 0, height = 0;
    EXPECT_TRUE(ReadImageHeaderSize(whole, &width, &height));
    EXPECT_EQ(width, 160);
    EXPECT_EQ(height, 120);
    EXPECT_TRUE(LoadGrayImage(whole).error.empty()) << LoadGrayImage(whole).error;
  }
  std::mt19937_64 rng(3);
  std::string noise(4000, '\0');
  for (char& c : noise) c = static_cast<char>(rng() & 0xff);
  const std::vector<std::filesystem::path> files = {
      write("empty.png", ""),
      write("random.png", noise),
      write("text.png", "this is not an image\n"),
      write("truncated.png", std::string(png.begin(), png.begin() + png.size() / 3)),
      write("truncated.jpg", std::string(jpg.begin(), jpg.begin() + jpg.size() * 2 / 3)),
      dir / "missing.png",
      dir,  // a folder
  };
  for (const std::filesystem::path& file : files) {
    const BoardObservation obs = DetectCheckerboardInFile(file, board, 1);
    EXPECT_FALSE(obs.found) << file;
    EXPECT_TRUE(obs.unreadable) << file << ": " << obs.reason;
    EXPECT_NE(obs.reason.find("unreadable image"), std::string::npos) << file << ": " << obs.reason;
    EXPECT_EQ(obs.camera, 1);
    EXPECT_EQ(obs.image_path, file.string());
  }
  // Decoded but unusable images.
  EXPECT_FALSE(ToGray(cv::Mat()).error.empty());
  EXPECT_FALSE(ToGray(cv::Mat(10, 10, CV_32F, cv::Scalar(NAN))).error.empty());
  EXPECT_FALSE(ToGray(cv::Mat(10, 10, CV_8UC2)).error.empty());
  EXPECT_TRUE(ToGray(cv::Mat(10, 10, CV_8UC3, cv::Scalar(1, 2, 3))).error.empty());
  for (const cv::Mat& image :
       {cv::Mat(), cv::Mat(1, 1, CV_32F, cv::Scalar(5)), cv::Mat(6, 6, CV_32F, cv::Scalar(5)),
        cv::Mat(480, 640, CV_32F, cv::Scalar(17)), cv::Mat(120, 160, CV_32F, cv::Scalar(NAN)),
        cv::Mat(120, 160, CV_8UC2, cv::Scalar(3, 4))}) {
    const BoardObservation obs = DetectCheckerboard(image, board);
    EXPECT_FALSE(obs.found);
    EXPECT_FALSE(obs.reason.empty());
  }
  // Pure noise: no board, and why.
  cv::Mat random_image(120, 160, CV_32F);
  cv::randu(random_image, 0.0, 255.0);
  const BoardObservation none = DetectCheckerboard(random_image, board);
  EXPECT_FALSE(none.found);
  EXPECT_NE(none.reason.find("no board found"), std::string::npos) << none.reason;
  // An invalid board spec.
  EXPECT_NE(
      DetectCheckerboard(random_image, CheckerboardSpec{1, 6, 0.04}).reason.find("invalid board"),
      std::string::npos);
}

TEST(CheckerboardDetector, WrongBoardSizeIsNamed) {
  const CheckerboardSpec board{9, 6, 0.04};
  const CameraRig rig = DefaultSimulationRig(160);
  const RenderCamera camera(rig.cameras[0], 1);
  const BoardRenderer renderer(board);
  const SE3d T_C_K(ExpQuaternion(Eigen::Vector3d(0.2, 0.1, 0.1)),
                   Eigen::Vector3d(-0.17, -0.1, 0.55));
  std::mt19937_64 rng(1);
  const cv::Mat gray =
      ToGray(renderer.Render(camera, T_C_K, DefaultVisibleSensor(), {}, &rng)).gray;
  ASSERT_TRUE(DetectCheckerboard(gray, board).found);
  const BoardObservation wrong = DetectCheckerboard(gray, CheckerboardSpec{8, 6, 0.04});
  EXPECT_FALSE(wrong.found);
  EXPECT_NE(wrong.reason.find("wrong board size? found a 9x6"), std::string::npos) << wrong.reason;
  // Squares counted instead of inner corners (10x7 for this 9x6 board): said so, with the grid
  // seen, so that calibrate's summary can suggest it.
  const BoardObservation squares = DetectCheckerboard(gray, CheckerboardSpec{10, 7, 0.04});
  EXPECT_FALSE(squares.found);
  EXPECT_NE(squares.reason.find("found a 9x6 pattern"), std::string::npos) << squares.reason;
  EXPECT_NE(squares.reason.find("count the squares"), std::string::npos) << squares.reason;
}

TEST(LoadGrayImage, RefusesImagesLargerThanAnyCameraBeforeDecoding) {
  // A decompression bomb: a small file whose header declares 40000 x 40000 pixels (1.6 Gpx, GBs to
  // decode). Refused from the header, with the size, for PNG, JPEG and PGM; the same small images
  // with honest headers load.
  const std::filesystem::path dir = testing::ScratchDir("bomb");
  const cv::Mat small(48, 64, CV_8UC1, cv::Scalar(128));
  const auto write = [&](const std::string& name, const std::vector<uchar>& bytes) {
    std::ofstream out(dir / name, std::ios::binary);
    out.write(reinterpret_cast<const char*>(bytes.data()),
              static_cast<std::streamsize>(bytes.size()));
    return dir / name;
  };
  const auto put16 = [](std::vector<uchar>* b, size_t at, uint32_t v) {
    (*b)[at] = static_cast<uchar>(v >> 8);
    (*b)[at + 1] = static_cast<uchar>(v);
  };
  std::vector<uchar> png, jpeg;
  ASSERT_TRUE(cv::imencode(".png", small, png));
  ASSERT_TRUE(cv::imencode(".jpg", small, jpeg));
  EXPECT_EQ(LoadGrayImage(write("ok.png", png)).gray.cols, 64);
  EXPECT_EQ(LoadGrayImage(write("ok.jpg", jpeg)).gray.rows, 48);
  for (size_t at : {16u, 20u}) {  // IHDR width and height, big-endian 32 bit
    png[at] = 0;
    png[at + 1] = 0;
    put16(&png, at + 2, 40000);
  }
  // JPEG: height and width of the first SOF marker (FF C0..CF, not C4/C8/CC).
  size_t sof = 2;
  while (sof + 9 < jpeg.size() &&
         !(jpeg[sof + 1] >= 0xC0 && jpeg[sof + 1] <= 0xCF && jpeg[sof + 1] != 0xC4 &&
           jpeg[sof + 1] != 0xC8 && jpeg[sof + 1] != 0xCC))
    sof += 2 + ((jpeg[sof + 2] << 8) | jpeg[sof + 3]);
  ASSERT_LT(sof + 9, jpeg.size());
  put16(&jpeg, sof + 5, 40000);
  put16(&jpeg, sof + 7, 40000);
  const std::string pgm = "P5\n# a comment\n40000 40000\n255\n" + std::string(100, '\x80');
  for (const std::filesystem::path& file :
       {write("bomb.png", png), write("bomb.jpg", jpeg),
        write("bomb.pgm", std::vector<uchar>(pgm.begin(), pgm.end()))}) {
    const GrayImage loaded = LoadGrayImage(file);
    EXPECT_TRUE(loaded.gray.empty()) << file;
    EXPECT_NE(loaded.error.find("40000 x 40000 pixels: larger than any calibration camera's"),
              std::string::npos)
        << file << ": " << loaded.error;
  }
}

}  // namespace
}  // namespace dualspec::calib
