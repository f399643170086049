#include "calib/detect/checkerboard_detector.h"

#include <Eigen/LU>
#include <Eigen/QR>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <iterator>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <sstream>
#include <system_error>

namespace dualspec::calib {

// ---------------------------------------------------------------------------------------------
// Loading

GrayImage ToGray(const cv::Mat& image) {
  GrayImage result;
  if (image.empty() || image.cols <= 0 || image.rows <= 0) {
    result.error = "empty image (0x0 pixels)";
    return result;
  }
  try {
    cv::Mat gray;
    switch (image.channels()) {
      case 1:
        gray = image;
        break;
      case 3:
        cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
        break;
      case 4:
        cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
        break;
      default:
        result.error = "unsupported image with " + std::to_string(image.channels()) + " channels";
        return result;
    }
    switch (image.depth()) {
      case CV_8U:
      case CV_8S:
        result.bit_depth = 8;
        break;
      case CV_16U:
      case CV_16S:
        result.bit_depth = 16;
        break;
      case CV_32F:
      case CV_64F:
        result.bit_depth = 32;
        break;
      default:
        result.error = "unsupported pixel type";
        return result;
    }
    gray.convertTo(result.gray, CV_32F);
    if (!cv::checkRange(result.gray)) {
      result.gray.release();
      result.error = "image has non-finite pixel values";
    }
  } catch (const cv::Exception& e) {
    result.gray.release();
    result.error = std::string("cannot convert the image: ") + e.what();
  }
  return result;
}

namespace {

// Larger images are refused before decoding (a 1 MB PNG can declare 30000 x 30000 pixels and
// take 7 GB to decode): beyond any calibration camera.
constexpr int64_t kMaxImageSide = 30000;
constexpr int64_t kMaxImagePixels = 200'000'000;

uint32_t BigEndian(const std::vector<uchar>& b, size_t at, int bytes) {
  uint32_t v = 0;
  for (int k = 0; k < bytes; ++k) v = (v << 8) | b[at + k];
  return v;
}

bool IsJpeg(const std::vector<uchar>& b) { return b.size() >= 4 && b[0] == 0xFF && b[1] == 0xD8; }

/// Position of a JPEG's first marker (after SOI) for which `wanted(marker)` holds, walking the
/// segments by their lengths: b.size() when the buffer ends first, nullopt when the walk meets
/// bytes that are not a marker.
template <class Wanted>
std::optional<size_t> FindJpegMarker(const std::vector<uchar>& b, Wanted wanted) {
  for (size_t at = 2; at + 4 <= b.size();) {
    if (b[at] != 0xFF) return std::nullopt;
    if (b[at + 1] == 0xFF) {  // fill bytes before a marker
      ++at;
      continue;
    }
    if (wanted(b[at + 1])) return at;
    at += 2 + BigEndian(b, at + 2, 2);
  }
  return b.size();
}

/// Width and height from the header of a PNG, JPEG or binary PNM file; false when the format is
/// another (TIFF: OpenCV's own limit applies) or the header is cut short.
bool HeaderImageSize(const std::vector<uchar>& b, int64_t* width, int64_t* height) {
  static const uchar kPng[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (b.size() >= 24 && std::equal(kPng, kPng + 8, b.begin())) {  // IHDR comes first
    *width = BigEndian(b, 16, 4);
    *height = BigEndian(b, 20, 4);
    return true;
  }
  if (IsJpeg(b)) {
    const std::optional<size_t> sof = FindJpegMarker(b, [](uchar marker) {
      return marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 && marker != 0xCC;
    });
    if (!sof || *sof + 9 > b.size()) return false;
    *height = BigEndian(b, *sof + 5, 2);
    *width = BigEndian(b, *sof + 7, 2);
    return true;
  }
  if (b.size() >= 2 && b[0] == 'P' && b[1] >= '1' && b[1] <= '6') {  // PNM: "P5 <w> <h> ..."
    std::string header(b.begin(),
                       b.begin() + static_cast<std::ptrdiff_t>(std::min<size_t>(b.size(), 256)));
    std::istringstream in(header.substr(2));
    std::string token;
    std::vector<int64_t> numbers;
    while (numbers.size() < 2 && in >> token) {
      if (token[0] == '#') {
        std::getline(in, token);
        continue;
      }
      try {
        numbers.push_back(std::stoll(token));
      } catch (const std::exception&) {
        return false;
      }
    }
    if (numbers.size() < 2 || numbers[0] <= 0 || numbers[1] <= 0) return false;
    *width = numbers[0];
    *height = numbers[1];
    return true;
  }
  return false;
}

/// A JPEG cut short (a copy interrupted, a full card) has no end-of-image marker after its scan
/// data. OpenCV decodes it anyway, with the missing rows grey, and the board is then "not found"
/// rather than the file named as damaged.
bool TruncatedJpeg(const std::vector<uchar>& b) {
  if (!IsJpeg(b)) return false;
  const std::optional<size_t> scan = FindJpegMarker(b, [](uchar marker) { return marker == 0xDA; });
  if (!scan) return false;             // not a marker structure: left to the decoder
  if (*scan >= b.size()) return true;  // ends before any scan data
  for (size_t at = b.size() - 1; at > *scan + 1; --at)
    if (b[at - 1] == 0xFF && b[at] == 0xD9) return false;
  return true;
}

}  // namespace

bool ReadImageHeaderSize(const std::filesystem::path& file, int64_t* width, int64_t* height) {
  std::error_code error;  // only files: opening a FIFO named like an image would block
  if (!std::filesystem::is_regular_file(file, error)) return false;
  std::ifstream in(file, std::ios::binary);
  if (!in) return false;
  std::vector<uchar> bytes(256 * 1024);  // a JPEG's SOF can follow a 64 kB EXIF block or two
  in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  bytes.resize(static_cast<size_t>(in.gcount()));
  return HeaderImageSize(bytes, width, height);
}

GrayImage LoadGrayImage(const std::filesystem::path& file) {
  GrayImage result;
  std::error_code error;
  if (!std::filesystem::is_regular_file(file, error)) {
    result.error = "unreadable image (not a file)";
    return result;
  }
  const auto size = std::filesystem::file_size(file, error);
  if (error) {
    result.error = "unreadable image (" + error.message() + ")";
    return result;
  }
  if (size == 0) {
    result.error = "unreadable image (empty file)";
    return result;
  }
  std::ifstream in(file, std::ios::binary);
  std::vector<uchar> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (!in.good() && !in.eof()) {
    result.error = "unreadable image (read error)";
    return result;
  }
  int64_t width = 0, height = 0;
  if (HeaderImageSize(bytes, &width, &height) &&
      (width > kMaxImageSide || height > kMaxImageSide || width * height > kMaxImagePixels)) {
    result.error = "unreadable image (" + std::to_string(width) + " x " + std::to_string(height) +
                   " pixels: larger than any calibration camera's, at most " +
                   std::to_string(kMaxImageSide) + " a side and " +
                   std::to_string(kMaxImagePixels / 1'000'000) + " Mpx)";
    return result;
  }
  if (TruncatedJpeg(bytes)) {
    result.error = "unreadable image (a JPEG cut short: no end-of-image marker)";
    return result;
  }
  cv::Mat decoded;
  try {
    decoded = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception&) {
    decoded.release();
  }
  if (decoded.empty()) {
    result.error = "unreadable image (corrupt or not a PNG/TIFF/JPEG/PGM)";
    return result;
  }
  return ToGray(decoded);
}

namespace {

// Values at the given percentiles of a CV_32F image (sorted copy of a subsample for big images).
std::pair<double, double> Percentiles(const cv::Mat& gray, double low, double high) {
  std::vector<float> values;
  const size_t total = gray.total();
  const size_t stride = std::max<size_t>(1, total / 200000);
  values.reserve(total / stride + 1);
  for (int v = 0; v < gray.rows; ++v) {
    const float* row = gray.ptr<float>(v);
    for (int u = 0; u < gray.cols; ++u) {
      if ((static_cast<size_t>(v) * gray.cols + u) % stride == 0) values.push_back(row[u]);
    }
  }
  const auto at = [&](double percent) {
    const size_t k =
        std::min(values.size() - 1,
                 static_cast<size_t>(std::llround(percent / 100.0 * (values.size() - 1))));
    std::nth_element(values.begin(), values.begin() + k, values.end());
    return static_cast<double>(values[k]);
  };
  const double lo = at(low);
  const double hi = at(high);
  return {lo, hi};
}

}  // namespace

cv::Mat StretchTo8Bit(const cv::Mat& gray, double low_percent, double high_percent) {
  cv::Mat source;
  if (gray.depth() == CV_32F) {
    source = gray;
  } else {
    gray.convertTo(source, CV_32F);
  }
  const auto [lo, hi] = Percentiles(source, low_percent, high_percent);
  cv::Mat out;
  if (!(hi > lo)) {
    out = cv::Mat(gray.size(), CV_8U, cv::Scalar(128));
    return out;
  }
  source.convertTo(out, CV_8U, 255.0 / (hi - lo), -255.0 * lo / (hi - lo));  // saturates
  return out;
}

// ---------------------------------------------------------------------------------------------
// Corner order

std::vector<Eigen::Vector2d> RotatedCornerOrder180(const std::vector<Eigen::Vector2d>& corners) {
  return std::vector<Eigen::Vector2d>(corners.rbegin(), corners.rend());
}

void RotateCornerOrder180(BoardObservation* observation) {
  std::reverse(observation->corners.begin(), observation->corners.end());
  std::reverse(observation->corner_sigma_px.begin(), observation->corner_sigma_px.end());
}

namespace {

double Bilinear(const cv::Mat& gray, double x, double y) {
  x = std::clamp(x, 0.0, gray.cols - 1.0);
  y = std::clamp(y, 0.0, gray.rows - 1.0);
  const int u = std::min(static_cast<int>(x), gray.cols - 2 < 0 ? 0 : gray.cols - 2);
  const int v = std::min(static_cast<int>(y), gray.rows - 2 < 0 ? 0 : gray.rows - 2);
  const double fx = x - u, fy = y - v;
  const int u1 = std::min(u + 1, gray.cols - 1), v1 = std::min(v + 1, gray.rows - 1);
  const double a = gray.at<float>(v, u), b = gray.at<float>(v, u1);
  const double c = gray.at<float>(v1, u), d = gray.at<float>(v1, u1);
  return (1 - fy) * ((1 - fx) * a + fx * b) + fy * ((1 - fx) * c + fx * d);
}

// A relabelling of a cols x rows grid: new (c, r) takes old index map(c, r).
struct GridMap {
  int kind;  // 0 id, 1 flip columns, 2 flip rows, 3 half turn, 4..7 the square-board extras
  int Old(const CheckerboardSpec& b, int c, int r) const {
    const int C = b.cols - 1, R = b.rows - 1;
    switch (kind) {
      case 0:
        return b.Index(c, r);
      case 1:
        return b.Index(C - c, r);
      case 2:
        return b.Index(c, R - r);
      case 3:
        return b.Index(C - c, R - r);
      case 4:
        return b.Index(r, c);  // transposes need cols == rows
      case 5:
        return b.Index(R - r, c);
      case 6:
        return b.Index(r, C - c);
      default:
        return b.Index(R - r, C - c);
    }
  }
};

}  // namespace

bool CanonicalizeCornerOrder(const cv::Mat& gray_in, const CheckerboardSpec& board,
                             Polarity polarity, std::vector<Eigen::Vector2d>* corners,
                             CornerOrder* order) {
  if (static_cast<int>(corners->size()) != board.NumCorners() || board.cols < 2 || board.rows < 2 ||
      gray_in.empty()) {
    return false;
  }
  cv::Mat gray;
  if (gray_in.type() == CV_32F) {
    gray = gray_in;
  } else {
    gray_in.convertTo(gray, CV_32F);
  }
  const std::vector<Eigen::Vector2d> old = *corners;
  const int num_maps = board.cols == board.rows ? 8 : 4;
  struct Candidate {
    int kind;
    double even_minus_odd;  // mean intensity of even-parity squares minus odd ones
    double x_axis_right;    // image-x component of the board's x axis
  };
  std::vector<Candidate> right_handed;
  for (int kind = 0; kind < num_maps; ++kind) {
    const GridMap map{kind};
    const auto at = [&](int c, int r) { return old[map.Old(board, c, r)]; };
    // Orientation: the board's x then y axes turn like the image's x then y (y down) when the
    // board is seen from its front, for any projection; summed over all cells for robustness.
    double cross = 0.0;
    double even = 0.0, odd = 0.0;
    int num_even = 0, num_odd = 0;
    Eigen::Vector2d x_axis = Eigen::Vector2d::Zero();
    for (int r = 0; r + 1 < board.rows; ++r) {
      for (int c = 0; c + 1 < board.cols; ++c) {
        const Eigen::Vector2d p = at(c, r);
        const Eigen::Vector2d dx = at(c + 1, r) - p;
        const Eigen::Vector2d dy = at(c, r + 1) - p;
        cross += dx.x() * dy.y() - dx.y() * dy.x();
        x_axis += dx;
        // The square between corners (c, r) and (c+1, r+1) has the parity of c + r; square (0, 0)
        // outside corner 0 is even. Sampled at its centre and around it.
        const Eigen::Vector2d q = at(c + 1, r + 1);
        const Eigen::Vector2d centre = 0.25 * (p + at(c + 1, r) + at(c, r + 1) + q);
        double value = 0.0;
        for (const Eigen::Vector2d& corner :
             {p, Eigen::Vector2d(at(c + 1, r)), Eigen::Vector2d(at(c, r + 1)), q}) {
          const Eigen::Vector2d s = centre + 0.3 * (corner - centre);
          value += Bilinear(gray, s.x(), s.y());
        }
        value += 2.0 * Bilinear(gray, centre.x(), centre.y());
        if ((c + r) % 2 == 0) {
          even += value;
          ++num_even;
        } else {
          odd += value;
          ++num_odd;
        }
      }
    }
    if (!(cross > 0.0)) continue;
    const double even_minus_odd =
        (num_even ? even / num_even : 0.0) - (num_odd ? odd / num_odd : 0.0);
    right_handed.push_back({kind, even_minus_odd, x_axis.normalized().x()});
  }
  if (right_handed.empty()) return false;  // degenerate grid (no consistent orientation)

  // Colour decides between right-handed orders whose squares differ in parity.
  const bool want_even_dark = polarity != Polarity::kInverted;
  std::vector<Candidate> kept;
  for (const Candidate& c : right_handed) {
    if ((c.even_minus_odd < 0.0) == want_even_dark) kept.push_back(c);
  }
  const bool colour_decided = !kept.empty() && kept.size() < right_handed.size();
  if (kept.empty()) kept = right_handed;  // no usable colour difference
  // Among orders colour cannot tell apart: the board's x axis closest to the image's +x.
  const Candidate best = *std::max_element(
      kept.begin(), kept.end(),
      [](const Candidate& a, const Candidate& b) { return a.x_axis_right < b.x_axis_right; });
  const GridMap map{best.kind};
  for (int r = 0; r < board.rows; ++r) {
    for (int c = 0; c < board.cols; ++c) (*corners)[board.Index(c, r)] = old[map.Old(board, c, r)];
  }
  if (order) {
    order->ambiguous_180 = kept.size() > 1 || (colour_decided && polarity == Polarity::kAuto);
    order->order_from_assumed_polarity = colour_decided && polarity == Polarity::kAuto;
    order->dark_squares_look_dark = best.even_minus_odd < 0.0;
  }
  return true;
}

// ---------------------------------------------------------------------------------------------
// Detection

namespace {

// One way of looking for the board: an 8-bit copy prepared somehow, then the SB detector.
enum class Variant {
  kStretch,      // the percentile-stretched image
  kBinarized,    // denoised, upsampled and thresholded at the local mean (see Prepare)
  kClaheMild,    // contrast-limited adaptive histogram equalisation, mild
  kClaheStrong,  // strong (washed-out, damaged or unevenly heated boards)
  kInverted,     // the stretched image inverted
};

struct Attempt {
  Variant variant;
  int factor;             // integer upsampling
  double blur = 0.0;      // kBinarized: Gaussian sigma in original pixels before upsampling
  int block_divisor = 8;  // kBinarized: threshold window = shorter side / this
  bool exhaustive = true;
};

std::string Describe(const Attempt& a) {
  std::ostringstream out;
  out << "x" << a.factor << " ";
  switch (a.variant) {
    case Variant::kStretch:
      out << "stretch";
      break;
    case Variant::kBinarized:
      out << "binarized(" << a.blur << ", 1/" << a.block_divisor << ")";
      break;
    case Variant::kClaheMild:
      out << "clahe(2)";
      break;
    case Variant::kClaheStrong:
      out << "clahe(8)";
      break;
    case Variant::kInverted:
      out << "inverted";
      break;
  }
  return out.str();
}

cv::Mat Upsample(const cv::Mat& image, int factor) {
  if (factor <= 1) return image;
  cv::Mat up;
  // Bicubic keeps OpenCV's pixel-centre convention: upsampled x maps to (x + 0.5) / f - 0.5.
  cv::resize(image, up, cv::Size(image.cols * factor, image.rows * factor), 0, 0, cv::INTER_CUBIC);
  return up;
}

// The 8-bit image an attempt runs the detector on.
cv::Mat Prepare(const cv::Mat& stretched, const Attempt& a) {
  cv::Mat out;
  switch (a.variant) {
    case Variant::kStretch:
      return Upsample(stretched, a.factor);
    case Variant::kInverted:
      return Upsample(255 - stretched, a.factor);
    case Variant::kClaheMild:
      cv::createCLAHE(2.0, cv::Size(8, 8))->apply(Upsample(stretched, a.factor), out);
      return out;
    case Variant::kClaheStrong:
      cv::createCLAHE(8.0, cv::Size(16, 16))->apply(Upsample(stretched, a.factor), out);
      return out;
    case Variant::kBinarized: {
      // Small, blurred, noisy thermal boards: the level halfway between the two square colours
      // still crosses at every corner (the blurred checker is point-symmetric there), so a
      // threshold at the local mean of a denoised, upsampled copy gives sharp squares with the
      // right topology, which the SB detector finds reliably.
      cv::Mat smooth;
      if (a.blur > 0.0) {
        cv::GaussianBlur(stretched, smooth, cv::Size(0, 0), a.blur);
      } else {
        smooth = stretched;
      }
      const cv::Mat up = Upsample(smooth, a.factor);
      const int block = std::max(3, (std::min(up.cols, up.rows) / a.block_divisor) | 1);
      cv::adaptiveThreshold(up, out, 255, cv::ADAPTIVE_THRESH_MEAN_C, cv::THRESH_BINARY, block, 0);
      return out;
    }
  }
  return out;
}

// findChessboardCornersSB draws from OpenCV's thread-local cv::theRNG(): seeding it makes a
// detection depend on the image only, not on what the thread detected before (and a detection
// that the refinement rejects can be retried with another seed).
bool FindGrid(const cv::Mat& image8, cv::Size pattern, bool exhaustive,
              std::vector<cv::Point2f>* found, uint64_t seed = 0x5eed) {
  found->clear();
  cv::theRNG().state = seed;
  try {
    const int flags = cv::CALIB_CB_NORMALIZE_IMAGE | (exhaustive ? cv::CALIB_CB_EXHAUSTIVE : 0);
    return cv::findChessboardCornersSB(image8, pattern, *found, flags) &&
           static_cast<int>(found->size()) == pattern.area();
  } catch (const cv::Exception&) {
    return false;
  }
}

// The attempts in order of cost and likelihood: the plain image first (visible cameras, big
// thermal ones), the binarised copy next (small, blurred, noisy thermal images), CLAHE for
// damaged or unevenly heated boards, the inverted image last.
std::vector<Attempt> Attempts(int shorter_side, const DetectorOptions& options) {
  const int max_factor = std::max(1, options.max_upsample);
  const int plain = std::clamp(options.plain_detection_size / shorter_side, 1, max_factor);
  const int binarized = std::clamp(
      (options.binarized_detection_size + shorter_side - 1) / shorter_side, 1, max_factor);
  std::vector<Attempt> attempts;
  attempts.push_back({Variant::kStretch, plain});
  attempts.push_back({Variant::kBinarized, binarized, 0.7, 8});
  attempts.push_back({Variant::kBinarized, binarized, 1.0, 12, false});
  if (options.try_clahe) {
    attempts.push_back({Variant::kClaheMild, plain});
    attempts.push_back({Variant::kClaheStrong, plain});
  }
  attempts.push_back({Variant::kBinarized, binarized, 1.0, 6});
  if (options.try_inverted) attempts.push_back({Variant::kInverted, plain});
  return attempts;
}

double NormalDistance(const Eigen::Vector2d& normal, const Eigen::Vector2d& d) {
  return std::abs(normal.dot(d));
}

// A reason for a failed detection from the largest checkerboard grid in the images, if any
// (SB with CALIB_CB_LARGER from a 3x3 pattern up): a part of the board or another board size.
std::string DiagnoseFailure(const std::vector<cv::Mat>& images8, const CheckerboardSpec& board) {
  int a = 0, b = 0;
  for (const cv::Mat& image8 : images8) {
    std::vector<cv::Point2f> found;
    cv::Mat meta;
    cv::theRNG().state = 0x5eed;  // deterministic (see FindGrid)
    try {
      if (!cv::findChessboardCornersSB(image8, cv::Size(3, 3), found,
                                       cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_LARGER, meta) ||
          meta.empty()) {
        continue;
      }
    } catch (const cv::Exception&) {
      continue;
    }
    // The grid's orientation is the detector's: compare the sizes as unordered pairs.
    if (meta.cols * meta.rows > a * b) {
      a = std::max(meta.cols, meta.rows);
      b = std::min(meta.cols, meta.rows);
    }
  }
  // Small grids turn up in clutter and noise; only a good part of a board says something.
  if (a * b < std::max(9, board.NumCorners() / 3)) return "";
  const int want_a = std::max(board.cols, board.rows), want_b = std::min(board.cols, board.rows);
  std::ostringstream why;
  const std::string expected = std::to_string(board.cols) + "x" + std::to_string(board.rows);
  if (a == want_a && b == want_b) return "";  // the board itself; nothing more to say
  if (a == want_a - 1 && b == want_b - 1) {
    // One fewer each way is what a board.yaml counting squares instead of inner corners sees.
    why << "no complete " << expected << " board: found a " << a << "x" << b
        << " pattern of inner corners, one fewer each way (does board.yaml count the squares? "
           "cols and rows are inner corners, one fewer than the squares; else a partial view)";
  } else if (a <= want_a && b <= want_b) {
    why << "no complete " << expected << " board: only a " << a << "x" << b
        << " part of it is visible (partial view, occlusion or damage)";
  } else {
    why << "no " << expected << " board found; wrong board size? found a " << a << "x" << b
        << " pattern of inner corners";
  }
  return why.str();
}

}  // namespace

namespace {

// True when the checker pattern goes on beyond the detected grid on some side, i.e. the grid is
// part of a larger board (a wrong size in board.yaml; detectors happily return a sub-grid). On a
// board of the given size, the squares one ring further out than the border squares are the
// margin or the background, which do not alternate; on a larger board they alternate like the
// inner squares. Positions come from the grid's homography (a square and a half outward).
bool PatternContinuesBeyond(const cv::Mat& gray, const CheckerboardSpec& board,
                            const std::vector<Eigen::Vector2d>& corners) {
  std::vector<cv::Point2f> grid, image;
  for (int r = 0; r < board.rows; ++r) {
    for (int c = 0; c < board.cols; ++c) {
      grid.emplace_back(static_cast<float>(c), static_cast<float>(r));
      const Eigen::Vector2d& p = corners[board.Index(c, r)];
      image.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()));
    }
  }
  const cv::Mat H = cv::findHomography(grid, image, 0);
  if (H.empty()) return false;
  const auto map = [&](double x, double y, Eigen::Vector2d* out) {
    const double w = H.at<double>(2, 0) * x + H.at<double>(2, 1) * y + H.at<double>(2, 2);
    if (!(std::abs(w) > 1e-12)) return false;
    *out =
        Eigen::Vector2d((H.at<double>(0, 0) * x + H.at<double>(0, 1) * y + H.at<double>(0, 2)) / w,
                        (H.at<double>(1, 0) * x + H.at<double>(1, 1) * y + H.at<double>(1, 2)) / w);
    return out->x() >= 1.0 && out->y() >= 1.0 && out->x() <= gray.cols - 2.0 &&
           out->y() <= gray.rows - 2.0;
  };
  // Square centres at grid coordinates (x, y), signed by their checker parity.
  // Half the mean difference between the two parities (0 for a uniform or smooth region),
  // signed: a continuation of the pattern has the inner squares' sign; the border squares, which
  // a slightly wrong extrapolation may hit instead, have the opposite one.
  const auto alternation = [&](const std::vector<Eigen::Vector2d>& centres, int* used) {
    double sum[2] = {0.0, 0.0};
    int count[2] = {0, 0};
    for (const Eigen::Vector2d& g : centres) {
      Eigen::Vector2d p;
      if (!map(g.x(), g.y(), &p)) continue;
      const int parity = static_cast<int>(std::lround(std::floor(g.x()) + std::floor(g.y()))) & 1;
      sum[parity] += Bilinear(gray, p.x(), p.y());
      ++count[parity];
    }
    *used = std::min(count[0], count[1]);
    return *used ? 0.5 * (sum[0] / count[0] - sum[1] / count[1]) : 0.0;
  };
  std::vector<Eigen::Vector2d> inner;
  for (int r = 0; r + 1 < board.rows; ++r) {
    for (int c = 0; c + 1 < board.cols; ++c) inner.emplace_back(c + 0.5, r + 0.5);
  }
  int used = 0;
  const double contrast = alternation(inner, &used);  // half the dark-light difference
  if (used < 2 || contrast == 0.0) return false;
  std::array<std::vector<Eigen::Vector2d>, 4> sides;
  // Alongside the border squares (not past the grid's corners, where a margin would mix in).
  for (int c = -1; c < board.cols; ++c) {
    sides[0].emplace_back(c + 0.5, -1.5);
    sides[1].emplace_back(c + 0.5, board.rows + 0.5);
  }
  for (int r = -1; r < board.rows; ++r) {
    sides[2].emplace_back(-1.5, r + 0.5);
    sides[3].emplace_back(board.cols + 0.5, r + 0.5);
  }
  for (const auto& side : sides) {
    const double a = alternation(side, &used);
    if (used >= 2 && a / contrast > 0.5) return true;
  }
  return false;
}

// The fitting window of corner (c, r) of a grid in canonical order.
CornerWindow WindowAt(const std::vector<Eigen::Vector2d>& corners, const CheckerboardSpec& board,
                      int c, int r, const DetectorOptions& options) {
  const auto at = [&](int cc, int rr) { return corners[board.Index(cc, rr)]; };
  const Eigen::Vector2d p = at(c, r);
  // Edge directions from the neighbours (one-sided on the board's border).
  const Eigen::Vector2d e1 = at(std::min(c + 1, board.cols - 1), r) - at(std::max(c - 1, 0), r);
  const Eigen::Vector2d e2 = at(c, std::min(r + 1, board.rows - 1)) - at(c, std::max(r - 1, 0));
  CornerWindow window;
  window.centre = p;
  window.edge1 = e1.normalized();
  window.edge2 = e2.normalized();
  const Eigen::Vector2d n1(-window.edge1.y(), window.edge1.x());
  const Eigen::Vector2d n2(-window.edge2.y(), window.edge2.x());
  // The next parallel edges pass through the neighbouring corners; the window stays clear of
  // them by window_margin_px so that only this corner's two edges are in it.
  double d1 = std::numeric_limits<double>::infinity();
  double d2 = std::numeric_limits<double>::infinity();
  if (r > 0) d1 = std::min(d1, NormalDistance(n1, at(c, r - 1) - p));
  if (r + 1 < board.rows) d1 = std::min(d1, NormalDistance(n1, at(c, r + 1) - p));
  if (c > 0) d2 = std::min(d2, NormalDistance(n2, at(c - 1, r) - p));
  if (c + 1 < board.cols) d2 = std::min(d2, NormalDistance(n2, at(c + 1, r) - p));
  const auto half_width = [&](double d) {
    return std::clamp(options.window_fraction * d - options.window_margin_px,
                      options.min_half_window_px, options.max_half_window_px);
  };
  window.half_width1 = half_width(d1);
  window.half_width2 = half_width(d2);
  return window;
}

// Curvature (1/px) of the grid line through corner (c, r) along the board's x axis
// (along_x) or y axis, with the sign of CornerWindow's curvature for an edge along `edge`.
// Perspective keeps lines straight, so this is the lens distortion's bending: smooth along the
// line, hence a polynomial (cubic from 5 corners, else quadratic) through all of the line's
// corners, v(u) in the frame of the line's chord, and its second derivative at the corner.
// Using the whole line keeps the corners' noise out of the curvature.
double GridLineCurvature(const std::vector<Eigen::Vector2d>& corners, const CheckerboardSpec& board,
                         int c, int r, bool along_x, const Eigen::Vector2d& edge) {
  const int length = along_x ? board.cols : board.rows;
  if (length < 3) return 0.0;
  const auto point = [&](int k) {
    return corners[along_x ? board.Index(k, r) : board.Index(c, k)];
  };
  Eigen::Vector2d t = point(length - 1) - point(0);
  if (t.dot(edge) < 0.0) t = -t;
  t.normalize();
  const Eigen::Vector2d n(-t.y(), t.x());
  const Eigen::Vector2d origin = point(0);
  const double scale = std::max(1.0, (point(length - 1) - origin).norm());
  const int degree = length >= 5 ? 3 : 2;
  Eigen::MatrixXd A(length, degree + 1);
  Eigen::VectorXd v(length);
  for (int k = 0; k < length; ++k) {
    const Eigen::Vector2d d = point(k) - origin;
    const double u = t.dot(d) / scale;  // scaled for conditioning
    for (int e = 0; e <= degree; ++e) A(k, e) = std::pow(u, e);
    v[k] = n.dot(d);
  }
  const Eigen::VectorXd coefficients = A.colPivHouseholderQr().solve(v);
  if (!coefficients.allFinite()) return 0.0;
  const double u = t.dot(point(along_x ? c : r) - origin) / scale;
  double second = 2.0 * coefficients[2];
  if (degree == 3) second += 6.0 * coefficients[3] * u;
  return second / (scale * scale);
}

double Median(std::vector<double> values) {
  if (values.empty()) return 0.0;
  std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
  return values[values.size() / 2];
}

// Fits every corner of the grid. Pass 1 fits all parameters the window can carry; corners in
// small windows (or that failed) are refitted with the blur fixed to the board's median, which
// the larger windows measured well (the PSF changes little across a board).
bool RefineGrid(const cv::Mat& gray, const CheckerboardSpec& board, const DetectorOptions& options,
                std::vector<Eigen::Vector2d>* corners, std::vector<double>* sigma,
                DetectionDetails* info, std::string* reason) {
  const std::vector<Eigen::Vector2d> start = *corners;
  std::vector<CornerWindow> windows;
  std::vector<CornerModelFit> fits(start.size());
  for (int r = 0; r < board.rows; ++r) {
    for (int c = 0; c < board.cols; ++c) windows.push_back(WindowAt(start, board, c, r, options));
  }
  std::vector<double> blurs, all_blurs;
  std::vector<CornerModelOptions> used(start.size(), options.corner_model);
  for (size_t k = 0; k < start.size(); ++k) {
    fits[k] = FitCornerModel(gray, windows[k], options.corner_model);
    if (!fits[k].ok) continue;
    all_blurs.push_back(fits[k].blur_sigma);
    if (fits[k].num_pixels >= options.min_pixels_for_blur) blurs.push_back(fits[k].blur_sigma);
  }
  // Tiny squares (all windows small): the median over every fit is the best there is.
  if (blurs.size() < 4) blurs = all_blurs;
  info->median_blur_sigma = Median(blurs);
  if (blurs.size() >= 4 && options.corner_model.fixed_blur_sigma <= 0.0) {
    CornerModelOptions fixed = options.corner_model;
    fixed.fixed_blur_sigma = info->median_blur_sigma;
    // With the blur known, the windows only need to clear the neighbouring edges by 1.5 blur
    // sigmas (their tails then add < 7% of the contrast at the window's rim, symmetrically):
    // more pixels for the small windows.
    DetectorOptions tight = options;
    tight.window_margin_px =
        std::min(options.window_margin_px, std::max(1.0, 1.5 * info->median_blur_sigma + 0.3));
    for (size_t k = 0; k < start.size(); ++k) {
      if (fits[k].ok && fits[k].num_pixels >= options.min_pixels_for_blur) continue;
      CornerModelFit refit = FitCornerModel(gray, windows[k], fixed);
      if (!refit.ok) {
        windows[k] = WindowAt(start, board, static_cast<int>(k) % board.cols,
                              static_cast<int>(k) / board.cols, tight);
        refit = FitCornerModel(gray, windows[k], fixed);
      }
      if (refit.ok || !fits[k].ok) {
        fits[k] = refit;
        used[k] = fixed;
      }
    }
  }
  // Lens distortion bends the straight edges: measured on the refined grid, the curvature of
  // each grid line goes into a second fit of the corners where it matters (sagitta at the
  // window's rim above 0.005 px). A straight-edge model pulls corners towards the image
  // centre by ~0.03 px per unit of normalised radius; fitting the curvature per corner instead
  // would cost ~30% of precision.
  if (!options.corner_model.fit_edge_curvature && options.use_grid_curvature) {
    std::vector<Eigen::Vector2d> refined = start;
    for (size_t k = 0; k < start.size(); ++k) {
      if (fits[k].ok) refined[k] = fits[k].corner;
    }
    for (size_t k = 0; k < start.size(); ++k) {
      if (!fits[k].ok) continue;
      const int c = static_cast<int>(k) % board.cols, r = static_cast<int>(k) / board.cols;
      CornerWindow window = windows[k];
      window.centre = refined[k];
      window.curvature1 = GridLineCurvature(refined, board, c, r, true, window.edge1);
      window.curvature2 = GridLineCurvature(refined, board, c, r, false, window.edge2);
      const double reach = std::max(window.half_width1, window.half_width2);
      const double sagitta =
          0.5 * std::max(std::abs(window.curvature1), std::abs(window.curvature2)) * reach * reach;
      if (!(sagitta > 0.005)) continue;
      const CornerModelFit refit = FitCornerModel(gray, window, used[k]);
      if (refit.ok) fits[k] = refit;
    }
  }
  int failed = 0;
  std::string first_failure;
  sigma->assign(start.size(), options.failed_corner_sigma_px);
  for (size_t k = 0; k < start.size(); ++k) {
    if (fits[k].ok) {
      (*corners)[k] = fits[k].corner;
      (*sigma)[k] = fits[k].sigma_px;
      continue;
    }
    if (failed++ == 0) {
      first_failure = "corner (" + std::to_string(k % board.cols) + ", " +
                      std::to_string(k / board.cols) + "): " + fits[k].failure;
    }
  }
  info->fits = std::move(fits);
  if (failed > options.max_failed_corner_fraction * board.NumCorners()) {
    std::ostringstream why;
    why << "sub-pixel refinement failed on " << failed << " of " << board.NumCorners()
        << " corners (" << first_failure << ")";
    *reason = why.str();
    return false;
  }
  return true;
}

}  // namespace

BoardObservation DetectCheckerboard(const cv::Mat& gray_in, const CheckerboardSpec& board,
                                    const DetectorOptions& options, DetectionDetails* details) {
  const auto start = std::chrono::steady_clock::now();
  BoardObservation obs;
  DetectionDetails local_details;
  DetectionDetails& info = details ? *details : local_details;
  info = DetectionDetails();
  const auto finish = [&]() {
    info.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return obs;
  };
  try {
    obs.image_width = gray_in.cols;
    obs.image_height = gray_in.rows;
    const std::string board_problem = board.Validate();
    if (!board_problem.empty()) {
      obs.reason = "invalid board: " + board_problem;
      return finish();
    }
    if (gray_in.empty() || gray_in.channels() != 1) {
      obs.reason = "unreadable image (empty or not grey)";
      obs.unreadable = true;
      return finish();
    }
    if (gray_in.cols < 2 * board.cols || gray_in.rows < 2 * board.rows) {
      obs.reason = "image too small for a " + std::to_string(board.cols) + "x" +
                   std::to_string(board.rows) + " board";
      return finish();
    }
    cv::Mat gray;
    if (gray_in.type() == CV_32F) {
      gray = gray_in;
    } else {
      gray_in.convertTo(gray, CV_32F);
    }
    if (!cv::checkRange(gray)) {
      obs.reason = "unreadable image (non-finite pixel values)";
      obs.unreadable = true;
      return finish();
    }
    const cv::Mat stretched = StretchTo8Bit(gray);
    const int shorter = std::min(gray.cols, gray.rows);
    const cv::Size pattern(board.cols, board.rows);
    const std::vector<Attempt> attempts = Attempts(shorter, options);
    std::string refinement_failure, continues;
    for (const Attempt& attempt : attempts) {
      const cv::Mat prepared = Prepare(stretched, attempt);
      for (int retry = 0; retry < 1 + options.retries; ++retry) {
        std::vector<cv::Point2f> found;
        if (!FindGrid(prepared, pattern, attempt.exhaustive, &found, 0x5eed + 7919 * retry)) break;
        const std::string method = Describe(attempt);
        std::vector<Eigen::Vector2d> corners(found.size());
        for (size_t i = 0; i < found.size(); ++i) {
          corners[i] = Eigen::Vector2d((found[i].x + 0.5) / attempt.factor - 0.5,
                                       (found[i].y + 0.5) / attempt.factor - 0.5);
        }
        CornerOrder order;
        if (!CanonicalizeCornerOrder(gray, board, options.polarity, &corners, &order)) continue;
        if (PatternContinuesBeyond(gray, board, corners)) {
          if (continues.empty()) {
            continues = "the checker pattern continues beyond the " + std::to_string(board.cols) +
                        "x" + std::to_string(board.rows) + " grid found (" + method +
                        "): wrong board size? board.yaml counts inner corners";
          }
          break;  // another seed finds the same sub-grid
        }
        DetectionDetails candidate;
        candidate.method = method;
        candidate.upsample = attempt.factor;
        candidate.detector_corners = corners;
        std::vector<double> sigma(corners.size(), options.failed_corner_sigma_px);
        if (options.refine) {
          std::string why;
          if (!RefineGrid(gray, board, options, &corners, &sigma, &candidate, &why)) {
            // A grid the model does not confirm (e.g. one row on the board's border instead of a
            // row of corners): keep looking with the other preprocessings.
            if (refinement_failure.empty())
              refinement_failure = "board found (" + method + ") but " + why;
            continue;
          }
        }
        candidate.seconds = info.seconds;
        info = std::move(candidate);
        obs.found = true;
        obs.corners = std::move(corners);
        obs.corner_sigma_px = std::move(sigma);
        obs.detection_method = method;
        obs.ambiguous_180 = order.ambiguous_180;
        obs.order_from_assumed_polarity = order.order_from_assumed_polarity;
        return finish();
      }
    }
    std::string diagnosis;
    if (options.diagnose_failures) {
      // On the plain and on the binarised copy: small thermal boards show only on the latter.
      diagnosis = DiagnoseFailure(
          {Upsample(stretched, attempts[0].factor), Prepare(stretched, attempts[1])}, board);
    }
    if (!continues.empty()) {
      obs.reason = diagnosis.find("wrong board size") != std::string::npos ? diagnosis : continues;
    } else if (!refinement_failure.empty()) {
      obs.reason = refinement_failure + ": damaged, occluded or too blurred";
    } else {
      obs.reason = diagnosis.empty() ? "no board found in either polarity" : diagnosis;
    }
  } catch (const std::exception& e) {
    obs.found = false;
    obs.corners.clear();
    obs.corner_sigma_px.clear();
    obs.reason = std::string("detection error: ") + e.what();
  }
  return finish();
}

BoardObservation DetectCheckerboardInFile(const std::filesystem::path& file,
                                          const CheckerboardSpec& board, int camera,
                                          const DetectorOptions& options,
                                          DetectionDetails* details) {
  BoardObservation obs;
  const GrayImage image = LoadGrayImage(file);
  if (image.error.empty()) {
    obs = DetectCheckerboard(image.gray, board, options, details);
  } else {
    obs.reason = image.error;
    obs.unreadable = true;
  }
  obs.stem = file.stem().string();
  obs.image_path = file.string();
  obs.camera = camera;
  return obs;
}

}  // namespace dualspec::calib
