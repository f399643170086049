#include "calib/detect/corner_model.h"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <vector>

#include "estimation/models/geometry/angles.h"

namespace dualspec::calib {

namespace {

constexpr double kInvSqrt2 = 0.70710678118654752440;
constexpr double kInvSqrt2Pi = 0.39894228040143267794;  // 1 / sqrt(2 pi)
// Beyond this many sigmas from an edge its blur is below 1e-8: the saddle is a product there.
constexpr double kFarFromEdge = 6.0;
// Below this blur sigma (px) the pixel integration uses 4 x 4 instead of 2 x 2 points.
constexpr double kSharpBlurPx = 0.45;
// Edge normals closer to parallel than this (|cos| of their angle) give no usable corner.
constexpr double kMaxAbsRho = 0.97;

// Gauss-Legendre nodes and weights on [-1, 1].
struct GaussLegendre {
  int n;
  std::array<double, 12> x;
  std::array<double, 12> w;
};

const GaussLegendre& Nodes(int n) {
  static const std::array<GaussLegendre, 6> table = [] {
    std::array<GaussLegendre, 6> t{};
    t[0] = {1, {0.0}, {2.0}};
    t[1] = {2, {-0.5773502691896257, 0.5773502691896257}, {1.0, 1.0}};
    t[2] = {3,
            {-0.7745966692414834, 0.0, 0.7745966692414834},
            {0.5555555555555556, 0.8888888888888888, 0.5555555555555556}};
    t[3] = {4,
            {-0.8611363115940526, -0.3399810435848563, 0.3399810435848563, 0.8611363115940526},
            {0.3478548451374538, 0.6521451548625461, 0.6521451548625461, 0.3478548451374538}};
    t[4] = {5,
            {-0.9061798459386640, -0.5384693101056831, 0.0, 0.5384693101056831, 0.9061798459386640},
            {0.2369268850561891, 0.4786286704993665, 0.5688888888888889, 0.4786286704993665,
             0.2369268850561891}};
    // 12 points for the Phi2 integral over the angle.
    t[5] = {12,
            {-0.9815606342467192, -0.9041172563704749, -0.7699026741943047, -0.5873179542866175,
             -0.3678314989981802, -0.1252334085114689, 0.1252334085114689, 0.3678314989981802,
             0.5873179542866175, 0.7699026741943047, 0.9041172563704749, 0.9815606342467192},
            {0.0471753363865118, 0.1069393259953184, 0.1600783285433462, 0.2031674267230659,
             0.2334925365383548, 0.2491470458134028, 0.2491470458134028, 0.2334925365383548,
             0.2031674267230659, 0.1600783285433462, 0.1069393259953184, 0.0471753363865118}};
    return t;
  }();
  return n >= 1 && n <= 5 ? table[n - 1] : table[5];
}

// Everything of the blurred saddle that depends on rho only.
struct RhoTerms {
  double rho = 0.0;
  double inv_sqrt2_one_minus = 0.0;  // 1 / sqrt(2 (1 - rho^2))
  double half_inv_one_minus = 0.0;   // 1 / (2 (1 - rho^2))
  double density_norm = 0.0;         // 1 / (2 pi sqrt(1 - rho^2))
  int n = 0;
  std::array<double, 12> sin_t{};
  std::array<double, 12> half_inv_cos2{};  // 1 / (2 cos^2 t)
  std::array<double, 12> weight{};         // (2 / pi) * quadrature weight on [0, asin rho]

  explicit RhoTerms(double r) : rho(r) {
    const double one_minus = 1.0 - rho * rho;
    inv_sqrt2_one_minus = 1.0 / std::sqrt(2.0 * one_minus);
    half_inv_one_minus = 0.5 / one_minus;
    density_norm = 1.0 / (2.0 * kPi * std::sqrt(one_minus));
    const double upper = std::asin(rho);
    if (std::abs(upper) < 1e-15) return;  // perpendicular edges: the saddle is a product
    const GaussLegendre& gl = Nodes(12);
    n = gl.n;
    for (int k = 0; k < n; ++k) {
      const double t = 0.5 * upper * (gl.x[k] + 1.0);
      const double c = std::cos(t);
      sin_t[k] = std::sin(t);
      half_inv_cos2[k] = 0.5 / (c * c);
      weight[k] = (2.0 / kPi) * 0.5 * upper * gl.w[k];
    }
  }
};

struct Saddle {
  double value, d_a, d_b, d_rho;
  // Second derivatives (for the PSF acting on a contrast gradient); d_ab equals d_rho.
  double d_aa, d_bb, d_arho, d_brho;
};

// S = E[sign(a - Z1) sign(b - Z2)] = erf(a/sqrt2) erf(b/sqrt2) + (2/pi) int_0^asin(rho)
// exp(-(a^2 + b^2 - 2ab sin t) / (2 cos^2 t)) dt, from Phi2 = Phi(a) Phi(b) + int_0^rho phi2 and
// dPhi2/drho = phi2. Derivatives in closed form: dS/da = 2 phi(a) erf(z_a / sqrt2) with
// z_a = (b - rho a) / sqrt(1 - rho^2), d2S/dadb = dS/drho = 4 phi2(a, b; rho),
// d2S/da2 = -a dS/da - rho d2S/dadb, d2S/dadrho = d2S/dadb (rho b - a) / (1 - rho^2).
Saddle EvaluateSaddle(double a, double b, const RhoTerms& r) {
  const double ea = std::erf(a * kInvSqrt2);
  const double eb = std::erf(b * kInvSqrt2);
  Saddle s{};
  if (std::abs(a) > kFarFromEdge || std::abs(b) > kFarFromEdge) {
    // Far from one edge the other edge's profile is all that is left (terms below 1e-8).
    s.value = ea * eb;
    if (std::abs(a) <= kFarFromEdge) {
      s.d_a = 2.0 * kInvSqrt2Pi * std::exp(-0.5 * a * a) * eb;
      s.d_aa = -a * s.d_a;
    }
    if (std::abs(b) <= kFarFromEdge) {
      s.d_b = 2.0 * kInvSqrt2Pi * std::exp(-0.5 * b * b) * ea;
      s.d_bb = -b * s.d_b;
    }
    return s;
  }
  double integral = 0.0;
  const double a2b2 = a * a + b * b;
  const double two_ab = 2.0 * a * b;
  for (int k = 0; k < r.n; ++k) {
    integral += r.weight[k] * std::exp(-(a2b2 - two_ab * r.sin_t[k]) * r.half_inv_cos2[k]);
  }
  s.value = ea * eb + integral;
  s.d_a = 2.0 * kInvSqrt2Pi * std::exp(-0.5 * a * a) *
          std::erf((b - r.rho * a) * r.inv_sqrt2_one_minus);
  s.d_b = 2.0 * kInvSqrt2Pi * std::exp(-0.5 * b * b) *
          std::erf((a - r.rho * b) * r.inv_sqrt2_one_minus);
  s.d_rho = 4.0 * r.density_norm * std::exp(-(a2b2 - two_ab * r.rho) * r.half_inv_one_minus);
  s.d_aa = -a * s.d_a - r.rho * s.d_rho;
  s.d_bb = -b * s.d_b - r.rho * s.d_rho;
  const double inv_one_minus = 2.0 * r.half_inv_one_minus;
  s.d_arho = s.d_rho * (r.rho * b - a) * inv_one_minus;
  s.d_brho = s.d_rho * (r.rho * a - b) * inv_one_minus;
  return s;
}

// Parameters: corner (2), edge normal angles (2), blur sigma, level, level gradient (2),
// half contrast, contrast gradient (2).
enum Param {
  kCx,
  kCy,
  kTheta1,
  kTheta2,
  kSigma,
  kLevel,
  kGx,
  kGy,
  kContrast,
  kHx,
  kHy,
  kKappa1,  // curvature of edge 1 (1/px): lens distortion bends straight edges
  kKappa2,
  kNumParams
};
using Vec = Eigen::Matrix<double, kNumParams, 1>;
using Mat = Eigen::Matrix<double, kNumParams, kNumParams>;
using Row = Eigen::Matrix<double, 1, kNumParams>;

struct Pixel {
  Eigen::Vector2d p;  // pixel centre
  double value;
};

class Problem {
 public:
  Problem(std::vector<Pixel> pixels, Eigen::Vector2d origin, double scale, int quadrature)
      : pixels_(std::move(pixels)), origin_(origin), inv_scale_(1.0 / scale) {
    const GaussLegendre& gl = Nodes(std::clamp(quadrature, 1, 5));
    for (int i = 0; i < gl.n; ++i) {
      for (int j = 0; j < gl.n; ++j) {
        offsets_.emplace_back(0.5 * gl.x[i], 0.5 * gl.x[j]);
        weights_.push_back(0.25 * gl.w[i] * gl.w[j]);
      }
    }
  }

  int size() const { return static_cast<int>(pixels_.size()); }
  const std::vector<Pixel>& pixels() const { return pixels_; }

  // Model minus data per pixel and, when jacobian is given, its rows.
  void Evaluate(const Vec& x, std::vector<double>* residuals, std::vector<Row>* jacobian) const {
    const Eigen::Vector2d c(x[kCx], x[kCy]);
    const Eigen::Vector2d n1(std::cos(x[kTheta1]), std::sin(x[kTheta1]));
    const Eigen::Vector2d n2(std::cos(x[kTheta2]), std::sin(x[kTheta2]));
    const Eigen::Vector2d n1_perp(-n1.y(), n1.x());
    const Eigen::Vector2d n2_perp(-n2.y(), n2.x());
    const double sigma = x[kSigma];
    const double inv_sigma = 1.0 / sigma;
    const RhoTerms rho(n1.dot(n2));
    const double d_rho_d_theta1 = -std::sin(x[kTheta1] - x[kTheta2]);
    // The contrast gradient per pixel and along the two edge normals.
    const Eigen::Vector2d h(x[kHx] * inv_scale_, x[kHy] * inv_scale_);
    const double alpha = h.dot(n1), beta = h.dot(n2);
    const double d_alpha_d_theta1 = h.dot(n1_perp), d_beta_d_theta2 = h.dot(n2_perp);
    residuals->resize(pixels_.size());
    if (jacobian) jacobian->resize(pixels_.size());
    for (size_t i = 0; i < pixels_.size(); ++i) {
      double value = 0.0;
      Row row = Row::Zero();
      for (size_t k = 0; k < offsets_.size(); ++k) {
        const Eigen::Vector2d p = pixels_[i].p + offsets_[k];
        const Eigen::Vector2d q = p - c;
        const Eigen::Vector2d g = (p - origin_) * inv_scale_;  // gradients in window units
        // Signed distances to the two edges, each a parabola through the corner: distortion
        // bends a straight edge by up to ~0.1 px across a window, and a straight-line model
        // would pull the corner towards the image centre (measured: 0.01 px at the edges).
        const double u1 = n1_perp.dot(q), v1 = n1.dot(q);
        const double u2 = n2_perp.dot(q), v2 = n2.dot(q);
        const double a = (v1 - 0.5 * x[kKappa1] * u1 * u1) * inv_sigma;
        const double b = (v2 - 0.5 * x[kKappa2] * u2 * u2) * inv_sigma;
        const Saddle s = EvaluateSaddle(a, b, rho);
        const double contrast = x[kContrast] + x[kHx] * g.x() + x[kHy] * g.y();
        // The PSF acts on the emitted pattern times its contrast. For a contrast varying
        // linearly, G * ((A + h.q) P) = (A + h.q) (G * P) + sigma^2 h . grad(G * P) exactly: the
        // second term is an apparent shift of the edges towards the brighter side by sigma^2
        // |h| / A, which a model without it would take for a corner shift (measured: 0.02 px
        // outwards on a steeply heated board).
        const double shift_term = sigma * (alpha * s.d_a + beta * s.d_b);
        const double w = weights_[k];
        value +=
            w * (x[kLevel] + x[kGx] * g.x() + x[kGy] * g.y() + contrast * s.value + shift_term);
        if (!jacobian) continue;
        const double wc = w * contrast;
        // sigma * grad of a and b (with respect to the point; minus with respect to c).
        const Eigen::Vector2d m1 = n1 - x[kKappa1] * u1 * n1_perp;
        const Eigen::Vector2d m2 = n2 - x[kKappa2] * u2 * n2_perp;
        const Eigen::Vector2d d_c = -(s.d_a * m1 + s.d_b * m2) * inv_sigma;
        const Eigen::Vector2d d_shift_d_c =
            -(alpha * (s.d_aa * m1 + s.d_rho * m2) + beta * (s.d_rho * m1 + s.d_bb * m2));
        row[kCx] += wc * d_c.x() + w * d_shift_d_c.x();
        row[kCy] += wc * d_c.y() + w * d_shift_d_c.y();
        const double da_dt1 = (u1 + x[kKappa1] * u1 * v1) * inv_sigma;
        const double db_dt2 = (u2 + x[kKappa2] * u2 * v2) * inv_sigma;
        const double da_dk1 = -0.5 * u1 * u1 * inv_sigma;
        const double db_dk2 = -0.5 * u2 * u2 * inv_sigma;
        row[kKappa1] +=
            wc * s.d_a * da_dk1 + w * sigma * (alpha * s.d_aa + beta * s.d_rho) * da_dk1;
        row[kKappa2] +=
            wc * s.d_b * db_dk2 + w * sigma * (alpha * s.d_rho + beta * s.d_bb) * db_dk2;
        const double drho_dt1 = d_rho_d_theta1, drho_dt2 = -d_rho_d_theta1;
        row[kTheta1] +=
            wc * (s.d_a * da_dt1 + s.d_rho * drho_dt1) +
            w * sigma *
                (d_alpha_d_theta1 * s.d_a + alpha * (s.d_aa * da_dt1 + s.d_arho * drho_dt1) +
                 beta * (s.d_rho * da_dt1 + s.d_brho * drho_dt1));
        row[kTheta2] +=
            wc * (s.d_b * db_dt2 + s.d_rho * drho_dt2) +
            w * sigma *
                (d_beta_d_theta2 * s.d_b + alpha * (s.d_rho * db_dt2 + s.d_arho * drho_dt2) +
                 beta * (s.d_bb * db_dt2 + s.d_brho * drho_dt2));
        row[kSigma] += wc * -(s.d_a * a + s.d_b * b) * inv_sigma +
                       w * ((alpha * s.d_a + beta * s.d_b) - (alpha * (a * s.d_aa + b * s.d_rho) +
                                                              beta * (a * s.d_rho + b * s.d_bb)));
        row[kLevel] += w;
        row[kGx] += w * g.x();
        row[kGy] += w * g.y();
        row[kContrast] += w * s.value;
        row[kHx] += w * (s.value * g.x() + sigma * (s.d_a * n1.x() + s.d_b * n2.x()) * inv_scale_);
        row[kHy] += w * (s.value * g.y() + sigma * (s.d_a * n1.y() + s.d_b * n2.y()) * inv_scale_);
      }
      (*residuals)[i] = value - pixels_[i].value;
      if (jacobian) (*jacobian)[i] = row;
    }
  }

 private:
  std::vector<Pixel> pixels_;
  Eigen::Vector2d origin_;
  double inv_scale_;
  std::vector<Eigen::Vector2d> offsets_;
  std::vector<double> weights_;
};

double RobustScale(const std::vector<double>& residuals) {
  std::vector<double> abs(residuals.size());
  for (size_t i = 0; i < residuals.size(); ++i) abs[i] = std::abs(residuals[i]);
  if (abs.empty()) return 1.0;
  const size_t mid = abs.size() / 2;
  std::nth_element(abs.begin(), abs.begin() + mid, abs.end());
  return 1.4826 * abs[mid];
}

// Huber cost and IRLS weights at a fixed scale; threshold <= 0 is plain least squares.
double HuberCost(const std::vector<double>& r, double threshold, std::vector<double>* weights) {
  double cost = 0.0;
  if (weights) weights->resize(r.size());
  for (size_t i = 0; i < r.size(); ++i) {
    const double e = std::abs(r[i]);
    if (threshold <= 0.0 || e <= threshold) {
      cost += 0.5 * e * e;
      if (weights) (*weights)[i] = 1.0;
    } else {
      cost += threshold * (e - 0.5 * threshold);
      if (weights) (*weights)[i] = threshold / e;
    }
  }
  return cost;
}

std::vector<Pixel> CollectPixels(const cv::Mat& image, const CornerWindow& window,
                                 const Eigen::Vector2d& n1, const Eigen::Vector2d& n2) {
  std::vector<Pixel> pixels;
  const double reach = std::max(window.half_width1, window.half_width2) /
                       std::max(0.2, std::abs(n1.x() * n2.y() - n1.y() * n2.x()));
  const int u0 = std::max(0, static_cast<int>(std::floor(window.centre.x() - reach)));
  const int u1 = std::min(image.cols - 1, static_cast<int>(std::ceil(window.centre.x() + reach)));
  const int v0 = std::max(0, static_cast<int>(std::floor(window.centre.y() - reach)));
  const int v1 = std::min(image.rows - 1, static_cast<int>(std::ceil(window.centre.y() + reach)));
  for (int v = v0; v <= v1; ++v) {
    for (int u = u0; u <= u1; ++u) {
      const Eigen::Vector2d p(u, v);
      const Eigen::Vector2d d = p - window.centre;
      if (std::abs(n1.dot(d)) > window.half_width1 || std::abs(n2.dot(d)) > window.half_width2) {
        continue;
      }
      const double value = image.depth() == CV_64F ? image.at<double>(v, u)
                                                   : static_cast<double>(image.at<float>(v, u));
      if (!std::isfinite(value)) continue;
      pixels.push_back({p, value});
    }
  }
  return pixels;
}

Eigen::Vector2d Normal(const Eigen::Vector2d& direction) {
  return Eigen::Vector2d(-direction.y(), direction.x()).normalized();
}

// One fit on a fixed set of pixels, starting from x (geometry given, linear parts solved first).
CornerModelFit FitOnce(const Problem& problem, const CornerWindow& window,
                       const CornerModelOptions& options, Vec* x) {
  CornerModelFit fit;
  fit.num_pixels = problem.size();
  std::array<bool, kNumParams> active;
  active.fill(true);
  // Small windows (tiny squares) cannot carry every parameter: the gradients go first. An
  // unmodelled level gradient does not move the corner to first order; an unmodelled contrast
  // gradient h does, by about (|h| / contrast) sigma^2 (~0.01 px for uneven heating on 80x60).
  if (!options.fit_level_gradient || problem.size() < options.min_pixels_for_level_gradient) {
    active[kGx] = active[kGy] = false;
  }
  if (!options.fit_contrast_gradient || problem.size() < options.min_pixels_for_contrast_gradient) {
    active[kHx] = active[kHy] = false;
  }
  if (options.fixed_blur_sigma > 0.0) active[kSigma] = false;
  if (!options.fit_edge_curvature || problem.size() < options.min_pixels_for_edge_curvature) {
    active[kKappa1] = active[kKappa2] = false;
  }
  const int num_active = static_cast<int>(std::count(active.begin(), active.end(), true));
  if (problem.size() < num_active + 4) {
    fit.failure = "window too small (" + std::to_string(problem.size()) + " pixels)";
    return fit;
  }

  std::vector<double> r;
  std::vector<Row> J;
  // Linear parameters for the starting geometry (the model is linear in them).
  {
    problem.Evaluate(*x, &r, &J);
    Mat H = Mat::Zero();
    Vec g = Vec::Zero();
    for (size_t i = 0; i < r.size(); ++i) {
      H.noalias() += J[i].transpose() * J[i];
      g.noalias() += J[i].transpose() * r[i];
    }
    constexpr int kNumLinear = 6;
    const int linear[kNumLinear] = {kLevel, kGx, kGy, kContrast, kHx, kHy};
    Eigen::Matrix<double, kNumLinear, kNumLinear> Hl =
        Eigen::Matrix<double, kNumLinear, kNumLinear>::Identity();
    Eigen::Matrix<double, kNumLinear, 1> gl = Eigen::Matrix<double, kNumLinear, 1>::Zero();
    for (int i = 0; i < kNumLinear; ++i) {
      if (!active[linear[i]]) continue;
      gl[i] = g[linear[i]];
      for (int j = 0; j < kNumLinear; ++j) {
        if (active[linear[j]]) Hl(i, j) = H(linear[i], linear[j]);
      }
    }
    const Eigen::Matrix<double, kNumLinear, 1> step = Hl.ldlt().solve(-gl);
    if (step.allFinite()) {
      for (int i = 0; i < kNumLinear; ++i) (*x)[linear[i]] += step[i];
    }
  }

  problem.Evaluate(*x, &r, &J);
  double scale = std::max(RobustScale(r), 1e-9);
  double threshold = options.huber_threshold * scale;
  std::vector<double> weights;
  double cost = HuberCost(r, threshold, &weights);
  double lambda = 1e-3;
  bool converged = false;
  double last_shift = std::numeric_limits<double>::infinity();
  int iteration = 0;
  Mat H;
  for (; iteration < options.max_iterations && !converged; ++iteration) {
    H.setZero();
    Vec g = Vec::Zero();
    for (size_t i = 0; i < r.size(); ++i) {
      H.noalias() += weights[i] * J[i].transpose() * J[i];
      g.noalias() += weights[i] * J[i].transpose() * r[i];
    }
    for (int p = 0; p < kNumParams; ++p) {
      if (active[p]) continue;
      H.row(p).setZero();
      H.col(p).setZero();
      H(p, p) = 1.0;
      g[p] = 0.0;
    }
    bool accepted = false;
    while (!accepted && lambda < 1e12) {
      Mat damped = H;
      for (int p = 0; p < kNumParams; ++p) damped(p, p) += lambda * std::max(H(p, p), 1e-12);
      const Vec step = damped.ldlt().solve(-g);
      if (!step.allFinite()) {
        lambda *= 10.0;
        continue;
      }
      Vec candidate = *x + step;
      candidate[kSigma] = std::max(candidate[kSigma], 0.05);
      const double rho = std::cos(candidate[kTheta1] - candidate[kTheta2]);
      if (std::abs(rho) >= kMaxAbsRho) {
        lambda *= 10.0;
        continue;
      }
      std::vector<double> r_candidate;
      problem.Evaluate(candidate, &r_candidate, nullptr);
      const double cost_candidate = HuberCost(r_candidate, threshold, nullptr);
      if (cost_candidate <= cost) {
        const double shift = step.head<2>().norm();
        last_shift = shift;
        const double decrease = (cost - cost_candidate) / std::max(cost, 1e-300);
        *x = candidate;
        problem.Evaluate(*x, &r, &J);
        // The robust scale follows the residuals; the costs compared inside one step share it.
        scale = std::max(RobustScale(r), 1e-9);
        threshold = options.huber_threshold * scale;
        cost = HuberCost(r, threshold, &weights);
        lambda = std::max(lambda * 0.3, 1e-9);
        accepted = true;
        if (shift < 1e-6 && decrease < 1e-9) converged = true;
      } else {
        lambda *= 10.0;
      }
    }
    if (!accepted) converged = true;  // no step lowers the cost: a minimum at this precision
  }
  fit.iterations = iteration;
  // Out of iterations while creeping along a flat valley of the nuisance parameters: the
  // corner itself has settled.
  if (!converged && last_shift < 1e-4) converged = true;

  // Covariance of the estimate from the weighted normal equations at the solution.
  H.setZero();
  double weighted_sq = 0.0, weight_sum = 0.0, sq = 0.0;
  for (size_t i = 0; i < r.size(); ++i) {
    H.noalias() += weights[i] * J[i].transpose() * J[i];
    weighted_sq += weights[i] * r[i] * r[i];
    weight_sum += weights[i];
    sq += r[i] * r[i];
  }
  for (int p = 0; p < kNumParams; ++p) {
    if (active[p]) continue;
    H.row(p).setZero();
    H.col(p).setZero();
    H(p, p) = 1.0;
  }
  const double dof = std::max(1.0, weight_sum - num_active);
  const double s2 = weighted_sq / dof;
  const Mat covariance = s2 * H.inverse();
  fit.corner = x->head<2>();
  fit.covariance = covariance.topLeftCorner<2, 2>();
  fit.sigma_px = std::sqrt(0.5 * fit.covariance.trace());
  fit.blur_sigma = (*x)[kSigma];
  fit.contrast = 2.0 * std::abs((*x)[kContrast]);
  fit.noise_rms = std::sqrt(sq / r.size());
  // Angle between the two edges as lines (the same as between their normals), 0..90 degrees.
  fit.edge_angle_deg =
      std::acos(std::clamp(std::abs(std::cos((*x)[kTheta1] - (*x)[kTheta2])), 0.0, 1.0)) *
      kRadToDeg;

  const Eigen::Vector2d n1(std::cos((*x)[kTheta1]), std::sin((*x)[kTheta1]));
  const Eigen::Vector2d n2(std::cos((*x)[kTheta2]), std::sin((*x)[kTheta2]));
  const Eigen::Vector2d d = fit.corner - window.centre;
  if (!x->allFinite() || !fit.covariance.allFinite() || !(fit.sigma_px >= 0.0)) {
    fit.failure = "fit diverged";
  } else if (!converged) {
    fit.failure = "fit did not converge";
  } else if (std::abs(n1.dot(d)) > 0.8 * window.half_width1 ||
             std::abs(n2.dot(d)) > 0.8 * window.half_width2) {
    fit.failure = "corner left the window";
  } else if (fit.blur_sigma > std::max(window.half_width1, window.half_width2)) {
    fit.failure = "blur wider than the window";
  } else if (!(std::abs((*x)[kContrast]) >
               std::max(3.0 * std::sqrt(s2), 1e-9 * std::max(1.0, std::abs((*x)[kLevel]))))) {
    // The floor keeps a noiseless uniform patch (s2 = 0, contrast 0) from passing.
    fit.failure = "no contrast";
  } else {
    fit.ok = true;
  }
  return fit;
}

}  // namespace

double BlurredSaddle(double a, double b, double rho) {
  return EvaluateSaddle(a, b, RhoTerms(rho)).value;
}

CornerModelFit FitCornerModel(const cv::Mat& image, const CornerWindow& window_in,
                              const CornerModelOptions& options) {
  CornerModelFit fit;
  if (image.empty() || image.channels() != 1 ||
      (image.depth() != CV_32F && image.depth() != CV_64F)) {
    fit.failure = "needs a single-channel float image";
    return fit;
  }
  if (!window_in.centre.allFinite() || !window_in.edge1.allFinite() ||
      !window_in.edge2.allFinite() || window_in.edge1.norm() < 1e-9 ||
      window_in.edge2.norm() < 1e-9 || !(window_in.half_width1 > 0.0) ||
      !(window_in.half_width2 > 0.0)) {
    fit.failure = "bad window";
    return fit;
  }
  CornerWindow window = window_in;
  const Eigen::Vector2d n1 = Normal(window.edge1);
  const Eigen::Vector2d n2 = Normal(window.edge2);
  if (std::abs(n1.dot(n2)) >= kMaxAbsRho) {
    fit.failure = "edges nearly parallel";
    return fit;
  }
  Vec x = Vec::Zero();
  x[kCx] = window.centre.x();
  x[kCy] = window.centre.y();
  x[kTheta1] = std::atan2(n1.y(), n1.x());
  x[kTheta2] = std::atan2(n2.y(), n2.x());
  x[kSigma] =
      options.fixed_blur_sigma > 0.0 ? options.fixed_blur_sigma : options.initial_blur_sigma;
  x[kKappa1] = window.curvature1;
  x[kKappa2] = window.curvature2;
  const Eigen::Vector2d start = window.centre;
  for (int round = 0; round < 4; ++round) {
    const double scale = std::max(window.half_width1, window.half_width2);
    // Two points per pixel side integrate an edge blurred by >= 0.45 px to ~1e-4 of the
    // contrast; sharper edges need four.
    const int quadrature = options.pixel_quadrature > 0 ? options.pixel_quadrature
                                                        : (x[kSigma] < kSharpBlurPx ? 4 : 2);
    const Problem problem(CollectPixels(image, window, n1, n2), window.centre, scale, quadrature);
    // Gradient parameters are per window unit: re-express them for the new window.
    Vec x_round = x;
    fit = FitOnce(problem, window, options, &x_round);
    if (!x_round.allFinite()) break;
    const double moved = (x_round.head<2>() - window.centre).norm();
    x = x_round;
    if ((x.head<2>() - start).norm() > options.max_shift_px) {
      fit.ok = false;
      fit.failure = "corner moved too far from the detection";
      return fit;
    }
    const bool needs_finer_quadrature =
        options.pixel_quadrature <= 0 && quadrature < 4 && x[kSigma] < kSharpBlurPx;
    if (!fit.ok || (moved <= options.recenter_shift_px && !needs_finer_quadrature)) break;
    // Re-centre the window on the estimate so that it stays balanced around the corner.
    window.centre = x.head<2>();
    for (int p = kLevel; p <= kHy; ++p) {
      if (p != kContrast) x[p] = 0.0;  // re-solved linearly in the next round
    }
  }
  return fit;
}

}  // namespace dualspec::calib
