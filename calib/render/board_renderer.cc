#include "calib/render/board_renderer.h"

#include <glog/logging.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <limits>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "calib/detect/image_set.h"
#include "estimation/io/atomic_file.h"
#include "estimation/io/board.h"
#include "estimation/io/camchain.h"
#include "estimation/io/csv.h"
#include "estimation/io/error.h"
#include "estimation/models/camera/camera.h"
#include "estimation/models/geometry/angles.h"

namespace dualspec::calib {

namespace {

// What a point of the scene is made of. Squares carry their index so that a pixel whose four
// corners see the same square lies entirely inside it (squares are convex).
enum Material : int { kBackground = -1, kMarginBase = 1 << 20 };

}  // namespace

// ---------------------------------------------------------------------------------------------
// RenderCamera

struct RenderCamera::Impl {
  std::optional<Camera> camera;  // the shared runtime model (estimation/models/camera)
  int oversample = 1;
  // Exact unit bearings of the corners of the fine pixels: (m w + 1) x (m h + 1) points at
  // pixel coordinates (i / m - 0.5, j / m - 0.5); NaN where the model has none. Shared by every
  // image of the camera.
  std::vector<Eigen::Vector3d> corner_bearings;

  bool Project(const Eigen::Vector3d& p, Eigen::Vector2d* pixel) const {
    return camera->Project(p, pixel);
  }
  bool Unproject(const Eigen::Vector2d& pixel, Eigen::Vector3d* bearing) const {
    return camera->Unproject(pixel, bearing);
  }
};

RenderCamera::RenderCamera(const CameraIntrinsics& intrinsics, int oversample)
    : impl_(std::make_unique<Impl>()) {
  std::string problem;
  impl_->camera = Camera::Create(intrinsics, &problem);
  if (!impl_->camera) throw std::invalid_argument("camera: " + problem);
  if (oversample < 1 || oversample > 8) {
    throw std::invalid_argument("camera: oversample must be in [1, 8]");
  }
  impl_->oversample = oversample;
  const int w = intrinsics.width * oversample;
  const int h = intrinsics.height * oversample;
  impl_->corner_bearings.resize(static_cast<size_t>(w + 1) * (h + 1));
  for (int j = 0; j <= h; ++j) {
    for (int i = 0; i <= w; ++i) {
      Eigen::Vector3d bearing;
      const Eigen::Vector2d pixel(static_cast<double>(i) / oversample - 0.5,
                                  static_cast<double>(j) / oversample - 0.5);
      if (!impl_->Unproject(pixel, &bearing)) {
        bearing.setConstant(std::numeric_limits<double>::quiet_NaN());
      }
      impl_->corner_bearings[static_cast<size_t>(j) * (w + 1) + i] = bearing;
    }
  }
}

int RenderCamera::oversample() const { return impl_->oversample; }

RenderCamera::~RenderCamera() = default;
RenderCamera::RenderCamera(RenderCamera&&) noexcept = default;
RenderCamera& RenderCamera::operator=(RenderCamera&&) noexcept = default;

const CameraIntrinsics& RenderCamera::intrinsics() const { return impl_->camera->intrinsics(); }
int RenderCamera::width() const { return impl_->camera->width(); }
int RenderCamera::height() const { return impl_->camera->height(); }
bool RenderCamera::Project(const Eigen::Vector3d& p_C, Eigen::Vector2d* pixel) const {
  return impl_->Project(p_C, pixel);
}
bool RenderCamera::Unproject(const Eigen::Vector2d& pixel, Eigen::Vector3d* bearing) const {
  return impl_->Unproject(pixel, bearing);
}

// ---------------------------------------------------------------------------------------------
// Geometry helpers

std::vector<Eigen::Vector2d> ProjectBoardCorners(const RenderCamera& camera, const SE3d& T_C_K,
                                                 const CheckerboardSpec& board,
                                                 std::vector<bool>* valid) {
  std::vector<Eigen::Vector2d> corners(board.NumCorners(), Eigen::Vector2d::Constant(NAN));
  if (valid) valid->assign(board.NumCorners(), false);
  for (int row = 0; row < board.rows; ++row) {
    for (int col = 0; col < board.cols; ++col) {
      Eigen::Vector2d pixel;
      const int index = board.Index(col, row);
      if (camera.Project(T_C_K * board.CornerInBoard(col, row), &pixel)) {
        corners[index] = pixel;
        if (valid) (*valid)[index] = true;
      }
    }
  }
  return corners;
}

bool BoardFullyInView(const RenderCamera& camera, const SE3d& T_C_K, const CheckerboardSpec& board,
                      double margin_px) {
  const double s = board.square_size;
  // The camera must look at the front of the board (z_K points away from it).
  const Eigen::Vector3d z_K_in_C = T_C_K.R().col(2);
  const Eigen::Vector3d centre =
      T_C_K * Eigen::Vector3d(0.5 * (board.cols - 1) * s, 0.5 * (board.rows - 1) * s, 0.0);
  if (!(z_K_in_C.dot(centre) > 0.0)) return false;
  // The outline of the checker area, densely: distortion bends its edges.
  const double x0 = -s, x1 = board.cols * s, y0 = -s, y1 = board.rows * s;
  constexpr int kSamples = 64;
  for (int side = 0; side < 4; ++side) {
    for (int k = 0; k <= kSamples; ++k) {
      const double t = static_cast<double>(k) / kSamples;
      Eigen::Vector3d p_K;
      switch (side) {
        case 0:
          p_K = {x0 + t * (x1 - x0), y0, 0.0};
          break;
        case 1:
          p_K = {x0 + t * (x1 - x0), y1, 0.0};
          break;
        case 2:
          p_K = {x0, y0 + t * (y1 - y0), 0.0};
          break;
        default:
          p_K = {x1, y0 + t * (y1 - y0), 0.0};
          break;
      }
      Eigen::Vector2d pixel;
      if (!camera.Project(T_C_K * p_K, &pixel)) return false;
      if (!(pixel.x() >= -0.5 + margin_px && pixel.x() <= camera.width() - 0.5 - margin_px &&
            pixel.y() >= -0.5 + margin_px && pixel.y() <= camera.height() - 0.5 - margin_px)) {
        return false;
      }
    }
  }
  return true;
}

// ---------------------------------------------------------------------------------------------
// SensorModel

std::string SensorModel::Validate() const {
  std::ostringstream why;
  if (supersample < 1 || supersample > 64) why << "supersample must be in [1, 64]; ";
  if (!(blur_sigma_px >= 0.0 && blur_sigma_px <= 20.0)) why << "blur_sigma_px must be in [0, 20]; ";
  if (!(vignetting >= 0.0 && vignetting < 1.0)) why << "vignetting must be in [0, 1); ";
  if (!(noise_sigma >= 0.0) || !std::isfinite(noise_sigma)) why << "noise_sigma must be >= 0; ";
  if (bit_depth != 8 && bit_depth != 16) why << "bit_depth must be 8 or 16; ";
  if (!(column_noise_sigma >= 0.0) || !std::isfinite(column_noise_sigma))
    why << "column_noise_sigma must be >= 0; ";
  if (!(heating_unevenness >= 0.0 && heating_unevenness <= 1.0))
    why << "heating_unevenness must be in [0, 1]; ";
  if (!(heating_radius > 0.0) || !std::isfinite(heating_radius))
    why << "heating_radius must be > 0; ";
  if (!(agc_low_percentile >= 0.0 && agc_low_percentile < agc_high_percentile &&
        agc_high_percentile <= 100.0))
    why << "need 0 <= agc_low_percentile < agc_high_percentile <= 100; ";
  if (kind == Kind::kVisible && !(illumination_gradient >= 0.0 && illumination_gradient < 1.0))
    why << "illumination_gradient must be in [0, 1); ";
  for (double v : {dark_level, light_level, background_level, ambient_counts, board_heat_counts,
                   square_contrast_counts}) {
    if (!std::isfinite(v)) why << "levels must be finite; ";
  }
  std::string text = why.str();
  if (text.size() >= 2) text.resize(text.size() - 2);
  return text;
}

// ---------------------------------------------------------------------------------------------
// BoardRenderer

BoardRenderer::BoardRenderer(CheckerboardSpec board, BoardAppearance appearance)
    : board_(board), appearance_(appearance) {
  const std::string problem = board_.Validate();
  if (!problem.empty()) throw std::invalid_argument("board: " + problem);
}

namespace {

// The material at board point (x, y): a square of the checker area (its index >= 0), the margin
// (one of four convex strips) or the background.
int Classify(const CheckerboardSpec& board, double margin, double x, double y) {
  const double s = board.square_size;
  const double x0 = -s, x1 = board.cols * s, y0 = -s, y1 = board.rows * s;
  if (x >= x0 && x < x1 && y >= y0 && y < y1) {
    const int i = std::clamp(static_cast<int>(std::floor(x / s)) + 1, 0, board.cols);
    const int j = std::clamp(static_cast<int>(std::floor(y / s)) + 1, 0, board.rows);
    return j * (board.cols + 1) + i;
  }
  if (x < x0 - margin || x >= x1 + margin || y < y0 - margin || y >= y1 + margin) {
    return kBackground;
  }
  if (y < y0) return kMarginBase + 0;
  if (y >= y1) return kMarginBase + 1;
  return kMarginBase + (x < x0 ? 2 : 3);
}

// Square (i, j) spans x in [(i-1) s, i s], y in [(j-1) s, j s]; square (0, 0), diagonally
// outside corner (0, 0), is one of the dark squares of the printed board.
bool IsDarkSquare(const CheckerboardSpec& board, int label) {
  const int i = label % (board.cols + 1);
  const int j = label / (board.cols + 1);
  return (i + j) % 2 == 0;
}

struct SceneContext {
  const CheckerboardSpec* board;
  const SensorModel* sensor;
  double margin;
  Eigen::Vector2d heat_centre;
  double heat_scale;  // 1 / (radius * half-diagonal)^2 / 2
};

// Far background (a wall behind the board): a smooth texture over viewing directions.
double BackgroundValue(const SceneContext& scene, const Eigen::Vector3d& bearing) {
  const double texture = 0.5 * std::sin(5.0 * bearing.x() + 1.3) * std::cos(4.0 * bearing.y()) +
                         0.3 * std::sin(11.0 * bearing.y() - 2.0 * bearing.x());
  const SensorModel& sensor = *scene.sensor;
  if (sensor.kind == SensorModel::Kind::kVisible) {
    return sensor.background_level * (1.0 + 0.15 * texture);
  }
  return sensor.ambient_counts + 0.1 * sensor.square_contrast_counts * texture;
}

double BoardValue(const SceneContext& scene, int label, double x, double y) {
  const SensorModel& sensor = *scene.sensor;
  const bool margin = label >= kMarginBase;
  const bool dark = !margin && IsDarkSquare(*scene.board, label);
  if (sensor.kind == SensorModel::Kind::kVisible) {
    return dark ? sensor.dark_level : sensor.light_level;
  }
  const double r2 = (Eigen::Vector2d(x, y) - scene.heat_centre).squaredNorm() * scene.heat_scale;
  const double heat = (1.0 - sensor.heating_unevenness) + sensor.heating_unevenness * std::exp(-r2);
  // Normal polarity: the printed board's light squares and its margin are the warm (emissive)
  // material; inverted: its dark squares are.
  const bool warm = sensor.inverted_polarity ? dark : !dark;
  return sensor.ambient_counts +
         heat * (sensor.board_heat_counts + (warm ? sensor.square_contrast_counts : 0.0));
}

// A convex polygon with few vertices (a pixel's footprint on the board, clipped).
struct Polygon {
  Polygon() {
    for (Eigen::Vector2d& v : p) v.setZero();  // copies never read uninitialised vertices
  }
  int n = 0;
  std::array<Eigen::Vector2d, 16> p;
};

// Keeps the part with coordinate `axis` on the side `keep_below` of `bound` (Sutherland-Hodgman).
Polygon ClipHalfPlane(const Polygon& in, int axis, double bound, bool keep_below) {
  Polygon out;
  const auto inside = [&](const Eigen::Vector2d& q) {
    return keep_below ? q[axis] <= bound : q[axis] >= bound;
  };
  for (int i = 0; i < in.n; ++i) {
    const Eigen::Vector2d& a = in.p[i];
    const Eigen::Vector2d& b = in.p[(i + 1) % in.n];
    const bool a_in = inside(a), b_in = inside(b);
    if (a_in && out.n < 16) out.p[out.n++] = a;
    if (a_in != b_in && out.n < 16) {
      const double t = (bound - a[axis]) / (b[axis] - a[axis]);
      out.p[out.n++] = a + t * (b - a);
    }
  }
  return out;
}

Polygon ClipRect(Polygon poly, double x0, double x1, double y0, double y1) {
  poly = ClipHalfPlane(poly, 0, x0, false);
  poly = ClipHalfPlane(poly, 0, x1, true);
  poly = ClipHalfPlane(poly, 1, y0, false);
  return ClipHalfPlane(poly, 1, y1, true);
}

// |area| and centroid.
double AreaAndCentroid(const Polygon& poly, Eigen::Vector2d* centroid) {
  double twice_area = 0.0;
  Eigen::Vector2d c = Eigen::Vector2d::Zero();
  for (int i = 0; i < poly.n; ++i) {
    const Eigen::Vector2d& a = poly.p[i];
    const Eigen::Vector2d& b = poly.p[(i + 1) % poly.n];
    const double cross = a.x() * b.y() - b.x() * a.y();
    twice_area += cross;
    c += cross * (a + b);
  }
  if (std::abs(twice_area) < 1e-300) {
    *centroid = poly.n > 0 ? poly.p[0] : Eigen::Vector2d::Zero();
    return 0.0;
  }
  *centroid = c / (3.0 * twice_area);
  return 0.5 * std::abs(twice_area);
}

}  // namespace

cv::Mat BoardRenderer::RenderIdeal(const RenderCamera& camera, const SE3d& T_C_K,
                                   const SensorModel& sensor) const {
  const RenderCamera::Impl& cam = *camera.impl_;
  const int m = cam.oversample;
  const int w = camera.width() * m;  // fine pixels
  const int h = camera.height() * m;
  const SE3d T_K_C = T_C_K.inverse();
  const Eigen::Matrix3d R_K_C = T_K_C.R();
  const Eigen::Vector3d p_K_C = T_K_C.translation();
  const double s = board_.square_size;

  SceneContext scene;
  scene.board = &board_;
  scene.sensor = &sensor;
  scene.margin = appearance_.margin_squares * s;
  scene.heat_centre = Eigen::Vector2d(0.5 * (board_.cols - 1) * s, 0.5 * (board_.rows - 1) * s);
  const double half_diagonal = 0.5 * s * std::hypot(board_.cols + 1, board_.rows + 1);
  const double radius = sensor.heating_radius * half_diagonal;
  scene.heat_scale = 0.5 / (radius * radius);

  // Ray -> (label, board point). A ray that misses the board sees the background.
  const auto trace = [&](const Eigen::Vector3d& bearing, Eigen::Vector2d* xy, bool* hit) {
    *hit = false;
    if (!std::isfinite(bearing.x())) return static_cast<int>(kBackground);
    const Eigen::Vector3d d = R_K_C * bearing;
    if (!(std::abs(d.z()) > 1e-12)) return static_cast<int>(kBackground);
    const double t = -p_K_C.z() / d.z();
    if (!(t > 0.0)) return static_cast<int>(kBackground);
    *xy = (p_K_C + t * d).head<2>();
    *hit = true;
    return Classify(board_, scene.margin, xy->x(), xy->y());
  };
  const auto value = [&](int label, const Eigen::Vector2d& xy, const Eigen::Vector3d& bearing) {
    return label == kBackground ? BackgroundValue(scene, bearing)
                                : BoardValue(scene, label, xy.x(), xy.y());
  };

  std::vector<int> labels(cam.corner_bearings.size());
  std::vector<Eigen::Vector2d> points(cam.corner_bearings.size(), Eigen::Vector2d::Zero());
  std::vector<char> hits(cam.corner_bearings.size(), 0);
  for (size_t k = 0; k < labels.size(); ++k) {
    bool hit = false;
    labels[k] = trace(cam.corner_bearings[k], &points[k], &hit);
    hits[k] = hit;
  }
  const double x0 = -s, x1 = board_.cols * s, y0 = -s, y1 = board_.rows * s;
  const double margin = scene.margin;
  // Exact area coverage of a pixel whose footprint on the board is the quadrilateral of its
  // corners' rays (the map is smooth, so its sides are straight to second order): the pixel's
  // mean is the mean over the pieces of background, margin and squares, each weighted by its
  // area in the IMAGE: a board area element dA at depth z covers f^2 (n . X) / z^3 dA of image,
  // and n . X is the same for the whole plane, so the weight is dA / z^3 at the piece's
  // centroid. Exact coverage matters: stratified subsamples err by ~1% of the contrast per edge
  // pixel, and board areas alone by ~0.3% on a tilted board.
  const Eigen::Matrix3d R_C_K = T_C_K.R();
  const Eigen::Vector3d p_C_K = T_C_K.translation();
  const auto image_weight = [&](double area, const Eigen::Vector2d& c) {
    const double z = R_C_K.row(2).head<2>().dot(c) + p_C_K.z();
    return z > 0.0 ? area / (z * z * z) : 0.0;
  };
  const auto footprint_value = [&](const Polygon& quad, const Eigen::Vector3d& bearing,
                                   double* value) {
    Eigen::Vector2d total_centroid;
    const double total = AreaAndCentroid(quad, &total_centroid);
    if (!(total > 1e-18)) return false;
    const Polygon on_board = ClipRect(quad, x0 - margin, x1 + margin, y0 - margin, y1 + margin);
    Eigen::Vector2d board_centroid;
    const double board_area = AreaAndCentroid(on_board, &board_centroid);
    const Polygon checker = ClipRect(on_board, x0, x1, y0, y1);
    Eigen::Vector2d checker_centroid;
    const double checker_area = AreaAndCentroid(checker, &checker_centroid);
    double sum = 0.0, weights = 0.0;
    const auto add = [&](double area, const Eigen::Vector2d& centroid, double v) {
      const double w = image_weight(area, centroid);
      sum += w * v;
      weights += w;
    };
    // Complements (background = footprint minus board, margin = board minus checker area) have
    // their centroids from the difference of the first moments.
    const double background_area = total - board_area;
    if (background_area > 1e-12 * total) {
      add(background_area, (total * total_centroid - board_area * board_centroid) / background_area,
          BackgroundValue(scene, bearing));
    }
    const double margin_area = board_area - checker_area;
    if (margin_area > 1e-12 * total) {
      const Eigen::Vector2d c =
          (board_area * board_centroid - checker_area * checker_centroid) / margin_area;
      add(margin_area, c, BoardValue(scene, kMarginBase, c.x(), c.y()));
    }
    if (checker_area > 0.0) {
      double lo_x = checker.p[0].x(), hi_x = lo_x, lo_y = checker.p[0].y(), hi_y = lo_y;
      for (int i = 1; i < checker.n; ++i) {
        lo_x = std::min(lo_x, checker.p[i].x());
        hi_x = std::max(hi_x, checker.p[i].x());
        lo_y = std::min(lo_y, checker.p[i].y());
        hi_y = std::max(hi_y, checker.p[i].y());
      }
      const int i0 = std::clamp(static_cast<int>(std::floor(lo_x / s)) + 1, 0, board_.cols);
      const int i1 = std::clamp(static_cast<int>(std::floor(hi_x / s)) + 1, 0, board_.cols);
      const int j0 = std::clamp(static_cast<int>(std::floor(lo_y / s)) + 1, 0, board_.rows);
      const int j1 = std::clamp(static_cast<int>(std::floor(hi_y / s)) + 1, 0, board_.rows);
      for (int j = j0; j <= j1; ++j) {
        for (int i = i0; i <= i1; ++i) {
          const Polygon piece = ClipRect(checker, (i - 1) * s, i * s, (j - 1) * s, j * s);
          Eigen::Vector2d c;
          const double a = AreaAndCentroid(piece, &c);
          if (a > 0.0) add(a, c, BoardValue(scene, j * (board_.cols + 1) + i, c.x(), c.y()));
        }
      }
    }
    if (!(weights > 0.0)) return false;
    *value = sum / weights;
    return true;
  };
  const int n = sensor.supersample;
  cv::Mat ideal(h, w, CV_64F);
  for (int v = 0; v < h; ++v) {
    double* out = ideal.ptr<double>(v);
    for (int u = 0; u < w; ++u) {
      const size_t k00 = static_cast<size_t>(v) * (w + 1) + u;
      const size_t k10 = k00 + 1, k01 = k00 + (w + 1), k11 = k01 + 1;
      const int label = labels[k00];
      bool uniform = labels[k10] == label && labels[k01] == label && labels[k11] == label;
      if (uniform && label == kBackground && hits[k00] && hits[k10] && hits[k01] && hits[k11]) {
        // The background is not convex: a board corner may poke into a pixel whose four
        // corners all miss the board.
        const std::array<Eigen::Vector2d, 4> quad = {points[k00], points[k10], points[k11],
                                                     points[k01]};
        for (const Eigen::Vector2d& tip :
             {Eigen::Vector2d(x0 - margin, y0 - margin), Eigen::Vector2d(x1 + margin, y0 - margin),
              Eigen::Vector2d(x0 - margin, y1 + margin),
              Eigen::Vector2d(x1 + margin, y1 + margin)}) {
          int positive = 0, negative = 0;
          for (int e = 0; e < 4; ++e) {
            const Eigen::Vector2d edge = quad[(e + 1) % 4] - quad[e];
            const Eigen::Vector2d to_tip = tip - quad[e];
            (edge.x() * to_tip.y() - edge.y() * to_tip.x() >= 0.0 ? positive : negative)++;
          }
          if (positive == 4 || negative == 4) uniform = false;
        }
      }
      if (uniform) {
        // The whole pixel sees one convex piece; its fields (heat, texture) are smooth, so the
        // value at the mean of the corners is the pixel's mean to second order.
        const Eigen::Vector2d xy = 0.25 * (points[k00] + points[k10] + points[k01] + points[k11]);
        Eigen::Vector3d bearing = cam.corner_bearings[k00] + cam.corner_bearings[k10] +
                                  cam.corner_bearings[k01] + cam.corner_bearings[k11];
        if (!std::isfinite(bearing.x())) bearing = Eigen::Vector3d(0, 0, 1);
        out[u] = value(label, xy, bearing.normalized());
        continue;
      }
      if (hits[k00] && hits[k10] && hits[k01] && hits[k11]) {
        Polygon quad;
        quad.n = 4;
        quad.p[0] = points[k00];
        quad.p[1] = points[k10];
        quad.p[2] = points[k11];
        quad.p[3] = points[k01];
        const Eigen::Vector3d centre_bearing =
            (cam.corner_bearings[k00] + cam.corner_bearings[k10] + cam.corner_bearings[k01] +
             cam.corner_bearings[k11])
                .normalized();
        if (footprint_value(quad, centre_bearing, &out[u])) continue;
      }
      // Rays that miss the board plane: average n x n subsamples through the exact model.
      double sum = 0.0;
      for (int sy = 0; sy < n; ++sy) {
        for (int sx = 0; sx < n; ++sx) {
          const Eigen::Vector2d pixel((u + (sx + 0.5) / n) / m - 0.5,
                                      (v + (sy + 0.5) / n) / m - 0.5);
          Eigen::Vector3d bearing;
          Eigen::Vector2d xy = Eigen::Vector2d::Zero();
          int sub_label = kBackground;
          bool hit = false;
          if (cam.Unproject(pixel, &bearing)) {
            sub_label = trace(bearing, &xy, &hit);
          } else {
            bearing = Eigen::Vector3d(0, 0, 1);
          }
          sum += value(sub_label, xy, bearing);
        }
      }
      out[u] = sum / (n * n);
    }
  }
  return ideal;
}

namespace {

double Percentile(const cv::Mat& image, double percent) {
  std::vector<double> values;
  values.reserve(image.total());
  for (int v = 0; v < image.rows; ++v) {
    const double* row = image.ptr<double>(v);
    values.insert(values.end(), row, row + image.cols);
  }
  const size_t k = std::min(
      values.size() - 1, static_cast<size_t>(std::llround(percent / 100.0 * (values.size() - 1))));
  std::nth_element(values.begin(), values.begin() + k, values.end());
  return values[k];
}

}  // namespace

cv::Mat BoardRenderer::ApplySensor(const cv::Mat& ideal, int oversample, const SensorModel& sensor,
                                   const std::vector<double>& column_offsets,
                                   std::mt19937_64* rng) {
  CHECK_EQ(ideal.type(), CV_64F);
  CHECK_GE(oversample, 1);
  CHECK(ideal.cols % oversample == 0 && ideal.rows % oversample == 0);
  const int w = ideal.cols / oversample;
  const int h = ideal.rows / oversample;
  const bool thermal = sensor.kind == SensorModel::Kind::kThermal;
  // The PSF acts on the fine image, whose pixels are exact area means; averaging blocks of
  // m x m fine pixels then gives box (pixel) * Gaussian * scene, with the Gaussian sampled
  // m times finer than a pixel so that its discretisation does not distort the corners.
  cv::Mat signal;
  if (sensor.blur_sigma_px > 0.0) {
    const double sigma = sensor.blur_sigma_px * oversample;
    cv::GaussianBlur(ideal, signal, cv::Size(0, 0), sigma, sigma, cv::BORDER_REFLECT);
  } else {
    signal = ideal.clone();
  }
  if (oversample > 1) {
    cv::Mat coarse;
    cv::resize(signal, coarse, cv::Size(w, h), 0, 0, cv::INTER_AREA);  // exact block means
    signal = coarse;
  }
  // Vignetting (and for the visible camera a gradient of the illumination). A thermal camera's
  // flat-field correction removes the falloff of the ambient level, so there it scales what is
  // above ambient: the board's contrast fades towards the corners.
  const double cx = 0.5 * (w - 1), cy = 0.5 * (h - 1);
  const double r_max2 = cx * cx + cy * cy;
  for (int v = 0; v < h; ++v) {
    double* row = signal.ptr<double>(v);
    for (int u = 0; u < w; ++u) {
      const double r2 = ((u - cx) * (u - cx) + (v - cy) * (v - cy)) / std::max(r_max2, 1.0);
      double gain = 1.0 - sensor.vignetting * r2 * (2.0 - r2);  // flat centre, 1 - v at corners
      if (!thermal) {
        gain *= 1.0 + sensor.illumination_gradient * (0.5 - u / std::max(1.0, w - 1.0));
        row[u] *= gain;
      } else {
        row[u] = sensor.ambient_counts + gain * (row[u] - sensor.ambient_counts);
      }
    }
  }
  std::normal_distribution<double> gauss(0.0, 1.0);
  for (int v = 0; v < h; ++v) {
    double* row = signal.ptr<double>(v);
    for (int u = 0; u < w; ++u) {
      if (u < static_cast<int>(column_offsets.size())) row[u] += column_offsets[u];
      if (sensor.noise_sigma > 0.0) row[u] += sensor.noise_sigma * gauss(*rng);
    }
  }
  const double max_value = sensor.bit_depth == 16 ? 65535.0 : 255.0;
  double scale = 1.0, offset = 0.0;
  if (!thermal) {
    scale = sensor.bit_depth == 16 ? 257.0 : 1.0;  // grey levels are on the 8-bit scale
  } else if (sensor.agc) {
    // A camera's automatic gain: a percentile stretch with 3% headroom at both ends.
    const double lo = Percentile(signal, sensor.agc_low_percentile);
    const double hi = Percentile(signal, sensor.agc_high_percentile);
    const double headroom = 0.03 * max_value;
    scale = (max_value - 2.0 * headroom) / std::max(hi - lo, 1e-9);
    offset = headroom - scale * lo;
  }
  cv::Mat out(h, w, sensor.bit_depth == 16 ? CV_16U : CV_8U);
  for (int v = 0; v < h; ++v) {
    const double* row = signal.ptr<double>(v);
    for (int u = 0; u < w; ++u) {
      const double value = std::clamp(std::round(scale * row[u] + offset), 0.0, max_value);
      if (sensor.bit_depth == 16) {
        out.at<uint16_t>(v, u) = static_cast<uint16_t>(value);
      } else {
        out.at<uint8_t>(v, u) = static_cast<uint8_t>(value);
      }
    }
  }
  return out;
}

cv::Mat BoardRenderer::Render(const RenderCamera& camera, const SE3d& T_C_K,
                              const SensorModel& sensor, const std::vector<double>& column_offsets,
                              std::mt19937_64* rng) const {
  return ApplySensor(RenderIdeal(camera, T_C_K, sensor), camera.oversample(), sensor,
                     column_offsets, rng);
}

// ---------------------------------------------------------------------------------------------
// Defaults

CameraRig DefaultSimulationRig(int thermal_width) {
  CameraRig rig;
  CameraIntrinsics visible;
  visible.model = CameraModelType::kPinholeRadtan;
  visible.width = 640;
  visible.height = 480;
  visible.params.resize(9);
  visible.params << 800.0, 799.0, 318.6, 241.3, -0.26, 0.085, 4e-4, -3e-4, -0.01;
  rig.names.push_back("cam0");
  rig.cameras.push_back(visible);
  rig.T_Ci_C0.push_back(SE3d::Identity());
  if (thermal_width > 0) {
    CameraIntrinsics thermal;
    thermal.model = CameraModelType::kPinholeRadtan;
    const double scale = thermal_width / 160.0;
    thermal.width = thermal_width;
    thermal.height = thermal_width * 3 / 4;
    thermal.params.resize(8);
    thermal.params << 200.0 * scale, 199.5 * scale, 80.4 * scale - 0.5 * (1 - scale),
        59.7 * scale - 0.5 * (1 - scale), -0.21, 0.11, -5e-4, 6e-4;
    rig.names.push_back("cam1");
    rig.cameras.push_back(thermal);
    // The thermal camera 4 cm to the right of the visible one, turned by about a degree.
    const Eigen::Vector3d phi(0.004, -0.012, 0.008);
    const SE3d T_C0_C1(ExpQuaternion(phi), Eigen::Vector3d(0.040, 0.002, -0.003));
    rig.T_Ci_C0.push_back(T_C0_C1.inverse());
  }
  return rig;
}

SensorModel DefaultVisibleSensor() {
  SensorModel sensor;
  sensor.kind = SensorModel::Kind::kVisible;
  sensor.blur_sigma_px = 0.6;
  sensor.noise_sigma = 2.0;
  sensor.vignetting = 0.25;
  return sensor;
}

SensorModel DefaultThermalSensor() {
  SensorModel sensor;
  sensor.kind = SensorModel::Kind::kThermal;
  sensor.blur_sigma_px = 0.8;
  sensor.noise_sigma = 4.0;  // counts, against a square contrast of 120: SNR 30
  sensor.column_noise_sigma = 2.0;
  sensor.vignetting = 0.2;
  sensor.heating_unevenness = 0.4;
  return sensor;
}

// ---------------------------------------------------------------------------------------------
// Pose sampling

std::string CalibrationSetSimulation::Validate() const {
  std::ostringstream why;
  if (rig.cameras.empty() || rig.cameras.size() > 2) why << "the rig needs 1 or 2 cameras; ";
  if (rig.T_Ci_C0.size() != rig.cameras.size()) why << "rig: one T_Ci_C0 per camera; ";
  if (sensors.size() != rig.cameras.size()) why << "one sensor model per camera; ";
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    const std::string p = ValidateCameraIntrinsics(rig.cameras[i]);
    if (!p.empty()) why << "cam" << i << ": " << p << "; ";
  }
  for (size_t i = 0; i < sensors.size(); ++i) {
    const std::string p = sensors[i].Validate();
    if (!p.empty()) why << "sensor " << i << ": " << p << "; ";
  }
  const std::string b = board.Validate();
  if (!b.empty()) why << "board: " << b << "; ";
  if (num_pairs < 1 || num_pairs > 100000) why << "num_pairs must be in [1, 100000]; ";
  if (poses.min_distance < 0 || poses.max_distance < 0 ||
      (poses.max_distance > 0 && poses.min_distance > poses.max_distance))
    why << "need 0 <= min_distance <= max_distance; ";
  if (!(poses.min_coverage >= 0 && poses.min_coverage < 1)) why << "min_coverage in [0, 1); ";
  if (!(poses.max_tilt_deg >= 0 && poses.max_tilt_deg < 85)) why << "max_tilt_deg in [0, 85); ";
  if (!(poses.max_roll_deg >= 0 && poses.max_roll_deg <= 180)) why << "max_roll_deg in [0, 180]; ";
  if (!(poses.partial_fraction >= 0 && poses.partial_fraction <= 1))
    why << "partial_fraction in [0, 1]; ";
  if (oversample < 0 || oversample > 8) why << "oversample in [0, 8]; ";
  if (!(appearance.margin_squares >= 0 && appearance.margin_squares < 10))
    why << "margin_squares in [0, 10); ";
  static const char* kExtensions[] = {"png", "tif", "tiff", "pgm"};
  if (std::find(std::begin(kExtensions), std::end(kExtensions), image_extension) ==
      std::end(kExtensions))
    why << "image_extension must be png, tif, tiff or pgm; ";
  std::string text = why.str();
  if (text.size() >= 2) text.resize(text.size() - 2);
  return text;
}

std::vector<SimulatedView> SampleViews(const CalibrationSetSimulation& sim) {
  const std::string problem = sim.Validate();
  if (!problem.empty()) throw std::invalid_argument(problem);
  const int num_cameras = static_cast<int>(sim.rig.cameras.size());
  std::vector<RenderCamera> cameras;
  for (const CameraIntrinsics& c : sim.rig.cameras) cameras.emplace_back(c, 1);  // projections only

  // Boards are placed in the camera with the narrower horizontal field of view, so that they fill
  // it; the other camera (wider) then usually sees them whole as well.
  int ref = 0;
  double ref_tan = std::numeric_limits<double>::infinity();
  for (int i = 0; i < num_cameras; ++i) {
    const CameraIntrinsics& c = sim.rig.cameras[i];
    const double t = 0.5 * c.width / c.params[0];
    if (t < ref_tan) {
      ref_tan = t;
      ref = i;
    }
  }
  const CheckerboardSpec& board = sim.board;
  const double s = board.square_size;
  const double width = (board.cols + 1) * s;
  const auto distance_for_fill = [&](double fill) { return width / (2.0 * fill * ref_tan); };
  double d_min = sim.poses.min_distance > 0 ? sim.poses.min_distance : distance_for_fill(0.9);
  double d_max = sim.poses.max_distance > 0 ? sim.poses.max_distance : distance_for_fill(0.65);
  if (d_max < d_min) std::swap(d_min, d_max);
  const SE3d T_C0_Cref = sim.rig.T_Ci_C0[ref].inverse();
  const Eigen::Vector3d centre_K(0.5 * (board.cols - 1) * s, 0.5 * (board.rows - 1) * s, 0.0);
  const RenderCamera& ref_camera = cameras[ref];

  std::vector<SimulatedView> views;
  for (int view = 0; view < sim.num_pairs; ++view) {
    std::seed_seq seq{static_cast<uint64_t>(sim.seed), static_cast<uint64_t>(view), uint64_t{71}};
    std::mt19937_64 rng(seq);
    std::uniform_real_distribution<double> uniform(0.0, 1.0);
    const bool partial = uniform(rng) < sim.poses.partial_fraction;
    bool placed = false;
    SimulatedView result;
    char stem[32];
    std::snprintf(stem, sizeof(stem), "view_%04d", view);
    result.stem = stem;
    for (int attempt = 0; attempt < sim.poses.max_attempts_per_view && !placed; ++attempt) {
      const double distance = d_min + (d_max - d_min) * uniform(rng);
      const double spread = partial ? 1.3 : 0.8;  // where the board centre may be, image fraction
      const Eigen::Vector2d target(
          (0.5 + spread * (uniform(rng) - 0.5)) * ref_camera.width() - 0.5,
          (0.5 + spread * (uniform(rng) - 0.5)) * ref_camera.height() - 0.5);
      Eigen::Vector3d ray;
      if (!ref_camera.Unproject(target, &ray)) continue;
      const double tilt = sim.poses.max_tilt_deg * kDegToRad * uniform(rng);
      const double tilt_axis = 2.0 * kPi * uniform(rng);
      const double roll = sim.poses.max_roll_deg * kDegToRad * (2.0 * uniform(rng) - 1.0);
      // K starts aligned with the camera (z_K along the ray: the camera sees the board's
      // front), is turned about its normal, then tilted about an axis in its plane.
      const Eigen::Quaterniond face =
          Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), ray);
      const Eigen::Quaterniond q_Cref_K =
          face *
          Eigen::Quaterniond(Eigen::AngleAxisd(
              tilt, Eigen::Vector3d(std::cos(tilt_axis), std::sin(tilt_axis), 0.0))) *
          Eigen::Quaterniond(Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()));
      const Eigen::Vector3d centre_Cref = distance * ray.normalized();
      const SE3d T_Cref_K(q_Cref_K, centre_Cref - (q_Cref_K * centre_K));
      const SE3d T_C0_K = T_C0_Cref * T_Cref_K;

      result.fully_in_view.assign(num_cameras, false);
      bool ok = true;
      for (int i = 0; i < num_cameras && ok; ++i) {
        const SE3d T_Ci_K = sim.rig.T_Ci_C0[i] * T_C0_K;
        result.fully_in_view[i] = BoardFullyInView(cameras[i], T_Ci_K, board, sim.poses.margin_px);
        // Keep the board's front towards every camera and not too oblique for a detector.
        const Eigen::Vector3d normal = T_Ci_K.R().col(2);
        const Eigen::Vector3d centre = T_Ci_K * centre_K;
        if (normal.dot(centre.normalized()) < std::cos(75.0 * kDegToRad)) ok = false;
      }
      if (!ok) continue;
      if (!partial) {
        placed = std::all_of(result.fully_in_view.begin(), result.fully_in_view.end(),
                             [](bool b) { return b; });
        for (int i = 0; i < num_cameras && placed; ++i) {
          const CameraIntrinsics& c = sim.rig.cameras[i];
          const auto corners = ProjectBoardCorners(cameras[i], sim.rig.T_Ci_C0[i] * T_C0_K, board);
          placed = MeasureCoverage(corners, c.width, c.height).coverage >= sim.poses.min_coverage;
        }
      } else {
        // Partly outside the reference image, with at least a third of the corners inside.
        std::vector<bool> valid;
        const auto corners =
            ProjectBoardCorners(ref_camera, sim.rig.T_Ci_C0[ref] * T_C0_K, board, &valid);
        int inside = 0;
        for (size_t k = 0; k < corners.size(); ++k) {
          inside += valid[k] && corners[k].x() > 0 && corners[k].y() > 0 &&
                    corners[k].x() < ref_camera.width() - 1 &&
                    corners[k].y() < ref_camera.height() - 1;
        }
        placed = !result.fully_in_view[ref] && 3 * inside >= board.NumCorners();
      }
      if (placed) result.T_C0_K = T_C0_K;
    }
    if (!placed) {
      throw std::invalid_argument(
          "could not place view " + std::to_string(view) +
          " so that the board is in view of the cameras; widen the distance range (now " +
          std::to_string(d_min) + " .. " + std::to_string(d_max) + " m) or reduce max_tilt_deg");
    }
    for (int i = 0; i < num_cameras; ++i) {
      result.corners.push_back(
          ProjectBoardCorners(cameras[i], sim.rig.T_Ci_C0[i] * result.T_C0_K, board));
    }
    views.push_back(std::move(result));
  }
  return views;
}

// ---------------------------------------------------------------------------------------------
// Writing a set

int AutoOversample(const SensorModel& sensor) {
  if (sensor.blur_sigma_px <= 0.0) return 1;
  return std::clamp(static_cast<int>(std::ceil(1.2 / sensor.blur_sigma_px - 1e-9)), 1, 4);
}

std::vector<io::OwnedFiles> SimulatedSetFiles() {
  const std::string images = "view_[0-9]+\\.(png|tif|tiff|pgm|jpg|jpeg)";
  // OUT is a simulator's set (the commands refuse a folder without truth/), so the robot poses
  // in it are a simulator's too.
  return {{"visible", images, ""},
          {"thermal", images, ""},
          {"", "robot_poses\\.csv", ""},
          {"truth",
           "camchain\\.yaml|poses\\.csv|corners\\.csv|views\\.csv|handeye\\.yaml|"
           "robot_poses\\.csv",
           ""}};
}

std::vector<SimulatedView> WriteSimulatedCalibrationSet(
    const CalibrationSetSimulation& sim, const std::filesystem::path& set_dir,
    const std::function<void(int done, int total)>& progress) {
  std::vector<SimulatedView> views = SampleViews(sim);  // validates
  const int num_cameras = static_cast<int>(sim.rig.cameras.size());
  std::vector<RenderCamera> cameras;
  for (int i = 0; i < num_cameras; ++i) {
    cameras.emplace_back(sim.rig.cameras[i],
                         sim.oversample > 0 ? sim.oversample : AutoOversample(sim.sensors[i]));
  }
  const BoardRenderer renderer(sim.board, sim.appearance);

  // Fixed-pattern column offsets: one draw per camera, the same in every image.
  std::vector<std::vector<double>> column_offsets(num_cameras);
  for (int i = 0; i < num_cameras; ++i) {
    const SensorModel& sensor = sim.sensors[i];
    if (sensor.column_noise_sigma <= 0.0) continue;
    std::seed_seq seq{static_cast<uint64_t>(sim.seed), static_cast<uint64_t>(i), uint64_t{29}};
    std::mt19937_64 rng(seq);
    std::normal_distribution<double> gauss(0.0, sensor.column_noise_sigma);
    for (int u = 0; u < cameras[i].width(); ++u) column_offsets[i].push_back(gauss(rng));
  }

  // Render everything in memory first: a failure leaves the folder untouched.
  const int num_jobs = static_cast<int>(views.size()) * num_cameras;
  std::vector<std::vector<uchar>> encoded(num_jobs);
  std::atomic<int> next{0};
  std::atomic<int> views_done{0};
  std::mutex mutex;
  std::string failure;
  const auto worker = [&]() {
    for (int job = next++; job < num_jobs; job = next++) {
      const int view = job / num_cameras;
      const int cam = job % num_cameras;
      try {
        std::seed_seq seq{static_cast<uint64_t>(sim.seed), static_cast<uint64_t>(view),
                          static_cast<uint64_t>(cam), uint64_t{5}};
        std::mt19937_64 rng(seq);
        const cv::Mat image =
            renderer.Render(cameras[cam], sim.rig.T_Ci_C0[cam] * views[view].T_C0_K,
                            sim.sensors[cam], column_offsets[cam], &rng);
        if (!cv::imencode("." + sim.image_extension, image, encoded[job])) {
          throw std::runtime_error("OpenCV cannot encode ." + sim.image_extension);
        }
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(mutex);
        if (failure.empty()) failure = e.what();
      }
      if (cam == num_cameras - 1) {
        const int done = ++views_done;
        if (progress) {
          std::lock_guard<std::mutex> lock(mutex);
          progress(done, static_cast<int>(views.size()));
        }
      }
    }
  };
  int num_threads =
      sim.num_threads > 0 ? sim.num_threads : static_cast<int>(std::thread::hardware_concurrency());
  num_threads = std::clamp(num_threads, 1, std::max(1, num_jobs));
  std::vector<std::thread> threads;
  for (int t = 1; t < num_threads; ++t) threads.emplace_back(worker);
  worker();
  for (std::thread& t : threads) t.join();
  if (!failure.empty()) throw std::runtime_error("rendering failed: " + failure);

  for (int job = 0; job < num_jobs; ++job) {
    const int view = job / num_cameras;
    const int cam = job % num_cameras;
    const std::filesystem::path file =
        set_dir / CameraFolder(cam) / (views[view].stem + "." + sim.image_extension);
    io::WriteFileAtomically(file, std::string(encoded[job].begin(), encoded[job].end()));
  }
  io::WriteBoard(set_dir / "board.yaml", sim.board);
  io::WriteCamchain(set_dir / "truth" / "camchain.yaml", sim.rig);

  io::CsvWriter poses(set_dir / "truth" / "poses.csv",
                      "#stem,p_x,p_y,p_z [m],q_w,q_x,q_y,q_z   (T_C0_K: board K in camera C0)");
  for (const SimulatedView& view : views) {
    const Eigen::Vector4d q = QuaternionToWxyz(view.T_C0_K.rotation());
    poses.Text(view.stem);
    for (int k = 0; k < 3; ++k) poses.Double(view.T_C0_K.translation()[k]);
    for (int k = 0; k < 4; ++k) poses.Double(q[k]);
    poses.EndRow();
  }
  poses.Commit();

  io::CsvWriter corners(set_dir / "truth" / "corners.csv",
                        "#stem,camera,col,row,u [px],v [px],in_image");
  io::CsvWriter view_table(set_dir / "truth" / "views.csv", "#stem,camera,fully_in_view");
  for (const SimulatedView& view : views) {
    for (int cam = 0; cam < num_cameras; ++cam) {
      view_table.Text(view.stem).Int(cam).Int(view.fully_in_view[cam] ? 1 : 0).EndRow();
      const int w = cameras[cam].width(), h = cameras[cam].height();
      for (int row = 0; row < sim.board.rows; ++row) {
        for (int col = 0; col < sim.board.cols; ++col) {
          const Eigen::Vector2d& c = view.corners[cam][sim.board.Index(col, row)];
          if (!std::isfinite(c.x())) continue;  // no projection
          const bool inside =
              c.x() >= -0.5 && c.y() >= -0.5 && c.x() <= w - 0.5 && c.y() <= h - 0.5;
          corners.Text(view.stem).Int(cam).Int(col).Int(row).Double(c.x()).Double(c.y());
          corners.Int(inside ? 1 : 0).EndRow();
        }
      }
    }
  }
  corners.Commit();
  view_table.Commit();
  return views;
}

}  // namespace dualspec::calib
