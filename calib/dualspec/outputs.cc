#include "calib/dualspec/outputs.h"

#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>
#include <random>
#include <sstream>
#include <stdexcept>

#include "estimation/io/atomic_file.h"
#include "estimation/io/json_writer.h"
#include "estimation/io/numbers.h"
#include "estimation/io/report_script.h"
#include "estimation/models/geometry/angles.h"
#include "estimation/models/geometry/so3.h"

namespace dualspec::calib {
namespace {

const char* const kCameraLabel[2] = {"visible", "thermal"};

std::vector<double> ToVector(const Eigen::MatrixXd& m) {
  // Row-major, as the YAML lists are read back.
  std::vector<double> values;
  for (Eigen::Index i = 0; i < m.rows(); ++i)
    for (Eigen::Index j = 0; j < m.cols(); ++j) values.push_back(m(i, j));
  return values;
}

std::vector<std::string> ParamNames(const CameraIntrinsics& intrinsics) {
  if (intrinsics.model == CameraModelType::kPinholeEquidistant)
    return {"fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"};
  std::vector<std::string> names = {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"};
  names.resize(intrinsics.params.size());
  return names;
}

/// Calibrated cameras in camchain order.
std::vector<int> CalibratedCameras(const CalibrationResult& result) {
  std::vector<int> cameras;
  for (int c = 0; c < 2; ++c)
    if (result.cameras[c].calibrated) cameras.push_back(c);
  return cameras;
}

/// An ImageGridMap as {"x": [...], "y": [...], "values": [[row], ...]}.
void WriteGrid(io::JsonWriter* json, const ImageGridMap& map) {
  json->Begin('{');
  json->Key("x").Numbers(map.x);
  json->Key("y").Numbers(map.y);
  json->Key("values").Begin('[');
  for (Eigen::Index i = 0; i < map.values.rows(); ++i) {
    json->Begin('[');
    for (Eigen::Index j = 0; j < map.values.cols(); ++j) json->Number(map.values(i, j));
    json->End(']');
  }
  json->End(']');
  json->End('}');
}

std::string CsvField(const std::string& text) {
  if (text.find_first_of(",\"\n") == std::string::npos) return text;
  std::string quoted = "\"";
  for (const char ch : text) quoted += ch == '"' ? std::string("\"\"") : std::string(1, ch);
  return quoted + "\"";
}

std::string ImageStatus(const ImageReport& image) {
  return image.used ? "used" : (image.found ? "rejected" : "not_found");
}

}  // namespace

io::Camchain MakeCamchain(const CalibrationResult& result) {
  io::Camchain camchain;
  for (int c : CalibratedCameras(result)) {
    const CameraResult& camera = result.cameras[c];
    camchain.rig.names.push_back("cam" + std::to_string(camchain.rig.cameras.size()));
    camchain.rig.cameras.push_back(camera.intrinsics);
    camchain.rig.T_Ci_C0.push_back(c == 1 && result.has_extrinsic ? result.T_C1_C0
                                                                  : SE3d::Identity());
    io::CamchainExtras extras;
    extras.spectrum = c == 0 ? "visible" : "thermal";
    const Eigen::VectorXd& sigma = camera.sigma;
    extras.lists["intrinsics_sigma"] = {sigma[0], sigma[1], sigma[2], sigma[3]};
    extras.lists["distortion_coeffs_sigma"] =
        std::vector<double>(sigma.data() + 4, sigma.data() + sigma.size());
    extras.lists["intrinsics_covariance"] = ToVector(camera.covariance);
    extras.scalars["reprojection_rms_px"] = camera.rms_px;
    extras.scalars["corner_noise_sigma_px"] = camera.noise_sigma_px;
    extras.scalars["num_views_used"] = camera.num_views_used;
    extras.scalars["num_corners_used"] = camera.num_corners_used;
    extras.scalars["num_outliers"] = camera.num_outliers;
    if (c == 1 && result.has_extrinsic) {
      extras.lists["T_cn_cnm1_rotation_sigma_deg"] = {result.rotation_sigma_deg.x(),
                                                      result.rotation_sigma_deg.y(),
                                                      result.rotation_sigma_deg.z()};
      extras.lists["T_cn_cnm1_translation_sigma_mm"] = {result.translation_sigma_mm.x(),
                                                        result.translation_sigma_mm.y(),
                                                        result.translation_sigma_mm.z()};
      extras.lists["T_cn_cnm1_covariance"] = ToVector(result.extrinsic_covariance);
      extras.lists["joint_covariance"] = ToVector(result.joint_covariance);
    }
    camchain.extras.push_back(extras);
  }
  return camchain;
}

std::string OpencvCalibrationYaml(const CalibrationResult& result) {
  cv::FileStorage fs(".yml", cv::FileStorage::WRITE | cv::FileStorage::MEMORY);
  fs.writeComment(
      "dualspec calibrate (docs/calibration.md). Camera i: K<i>, D<i> (radtan: k1 k2 p1 p2 "
      "[k3], cv::calibrateCamera's order; equidistant: k1..k4, cv::fisheye), image_size<i> "
      "[w, h]. R, T: x_cam1 = R x_cam0 + T (T in m).");
  int index = 0;
  for (int c : CalibratedCameras(result)) {
    const CameraResult& camera = result.cameras[c];
    const Eigen::VectorXd& p = camera.intrinsics.params;
    cv::Mat K = (cv::Mat_<double>(3, 3) << p[0], 0, p[2], 0, p[1], p[3], 0, 0, 1);
    cv::Mat D(1, static_cast<int>(p.size() - 4), CV_64F);
    for (int i = 4; i < p.size(); ++i) D.at<double>(0, i - 4) = p[i];
    const std::string i = std::to_string(index++);
    fs << "camera" + i << kCameraLabel[c];
    fs << "distortion_model" + i
       << (camera.intrinsics.model == CameraModelType::kPinholeEquidistant ? "equidistant"
                                                                           : "radtan");
    fs << "image_size" + i << std::vector<int>{camera.intrinsics.width, camera.intrinsics.height};
    fs << "K" + i << K;
    fs << "D" + i << D;
    fs << "rms" + i << camera.rms_px;
  }
  if (result.has_extrinsic) {
    cv::Mat R, T;
    cv::eigen2cv(Eigen::Matrix3d(result.T_C1_C0.R()), R);
    cv::eigen2cv(Eigen::Vector3d(result.T_C1_C0.translation()), T);
    fs << "R" << R << "T" << T;
  }
  return fs.releaseAndGetString();
}

namespace {

// The image's name as corners.vnl gives it: relative to SET when inside it. Lexically, not
// std::filesystem::relative, which resolves symbolic links (a set of links to the images would
// get their targets' paths).
std::string VnlName(const std::string& image_path, const std::filesystem::path& set_dir) {
  std::filesystem::path name = image_path;
  if (!set_dir.empty()) {
    std::error_code file_error, dir_error;
    const std::filesystem::path file =
        std::filesystem::absolute(name, file_error).lexically_normal();
    const std::filesystem::path dir =
        std::filesystem::absolute(set_dir, dir_error).lexically_normal();
    const std::filesystem::path relative = file.lexically_relative(dir);
    if (!file_error && !dir_error && !relative.empty() && *relative.begin() != "..")
      name = relative;
  }
  return name.generic_string();
}

}  // namespace

std::string CornersVnlWarning(const CalibrationResult& result,
                              const std::filesystem::path& set_dir) {
  int blank = 0;
  std::string first;
  for (const ImageReport& image : result.images) {
    const std::string name = VnlName(image.image_path, set_dir);
    if (name.find_first_of(" \t\n\r") == std::string::npos) continue;
    if (blank++ == 0)
      for (const char ch : name)  // a line break shown as \n, not broken into the message
        first += ch == '\n'   ? std::string("\\n")
                 : ch == '\r' ? std::string("\\r")
                              : std::string(1, ch);
  }
  if (blank == 0) return "";
  return "corners.vnl: " + std::to_string(blank) +
         " image name(s) contain blanks or line breaks (first: '" + first +
         "'), which mrcal's whitespace-separated vnlog cannot hold; rename those images "
         "to read corners.vnl with mrcal";
}

std::string CornersVnl(const CalibrationResult& result, const std::filesystem::path& set_dir) {
  std::ostringstream out;
  out << "## dualspec calibrate: board " << result.board.cols << "x" << result.board.rows
      << ", corners row-major in the board's order (after any 180-degree reordering)\n";
  out << "# filename x y level\n";
  char line[64];
  for (const ImageReport& image : result.images) {
    const std::string file = VnlName(image.image_path, set_dir);
    if (!image.found || image.corners.empty()) {
      out << file << " - - -\n";
      continue;
    }
    for (const Eigen::Vector2d& corner : image.corners) {
      if (!corner.allFinite()) {
        out << file << " - - -\n";
        continue;
      }
      std::snprintf(line, sizeof(line), " %.6f %.6f 0\n", corner.x(), corner.y());
      out << file << line;
    }
  }
  return out.str();
}

std::string ResidualsCsv(const CalibrationResult& result) {
  std::ostringstream out;
  out << "stem,camera,file,status,reason,corners,inliers,coverage,rms_px,flipped_180\n";
  for (const ImageReport& image : result.images) {
    out << CsvField(image.stem) << "," << kCameraLabel[image.camera] << ","
        << CsvField(image.image_path) << "," << ImageStatus(image) << "," << CsvField(image.reason)
        << "," << image.num_corners << "," << image.num_inliers << ","
        << io::FormatFixed(image.coverage, 3) << ","
        << (image.found && image.rms_px > 0.0 ? io::FormatFixed(image.rms_px, 4) : "") << ","
        << (image.flipped_180 ? 1 : 0) << "\n";
  }
  return out.str();
}

std::string ReportJson(const CalibrationResult& result) {
  io::JsonWriter json;
  json.Begin('{');
  json.Key("board").Begin('{');
  json.Key("cols").Number(result.board.cols);
  json.Key("rows").Number(result.board.rows);
  json.Key("square_size").Number(result.board.square_size);
  json.End('}');
  json.Key("model").String(ToString(result.options.models));
  json.Key("robust_loss").String(ToString(result.options.robust_loss));
  json.Key("robust_loss_px").Number(result.options.robust_loss_px);
  json.Key("outlier_k").Number(result.options.outlier_k);
  json.Key("min_coverage").Number(result.options.min_coverage);
  json.Key("uncertainty_range_m").Number(result.options.uncertainty_range_m);
  json.Key("residual_variance").Number(result.residual_variance);
  json.Key("num_residuals").Number(result.num_residuals);
  json.Key("num_parameters").Number(result.num_parameters);
  json.Key("num_pairs_used").Number(result.num_pairs_used);
  json.Key("num_flipped").Number(result.num_flipped);
  json.Key("outlier_rounds").Number(result.outlier_rounds);
  json.Key("solve_seconds").Number(result.solve_seconds);
  json.Key("warnings").Begin('[');
  for (const std::string& warning : result.warnings) json.String(warning);
  json.End(']');
  json.Key("cameras").Begin('[');
  for (int c = 0; c < 2; ++c) {
    const CameraResult& camera = result.cameras[c];
    if (!camera.calibrated) continue;
    json.Begin('{');
    json.Key("camera").Number(c);
    json.Key("label").String(kCameraLabel[c]);
    json.Key("width").Number(camera.intrinsics.width);
    json.Key("height").Number(camera.intrinsics.height);
    json.Key("param_names").Begin('[');
    for (const std::string& name : ParamNames(camera.intrinsics)) json.String(name);
    json.End(']');
    json.Key("params").Numbers(
        std::vector<double>(camera.intrinsics.params.data(),
                            camera.intrinsics.params.data() + camera.intrinsics.params.size()));
    json.Key("sigma").Numbers(
        std::vector<double>(camera.sigma.data(), camera.sigma.data() + camera.sigma.size()));
    json.Key("rms_px").Number(camera.rms_px);
    json.Key("noise_sigma_px").Number(camera.noise_sigma_px);
    json.Key("num_views_found").Number(camera.num_views_found);
    json.Key("num_views_used").Number(camera.num_views_used);
    json.Key("num_corners_used").Number(camera.num_corners_used);
    json.Key("num_outliers").Number(camera.num_outliers);
    json.Key("residuals").Begin('{');
    json.Key("dx").Begin('[');
    for (const CornerResidual& r : result.residuals)
      if (result.images[r.image].camera == c) json.Number(r.residual_px.x());
    json.End(']');
    json.Key("dy").Begin('[');
    for (const CornerResidual& r : result.residuals)
      if (result.images[r.image].camera == c) json.Number(r.residual_px.y());
    json.End(']');
    json.Key("inlier").Begin('[');
    for (const CornerResidual& r : result.residuals)
      if (result.images[r.image].camera == c) json.Bool(r.inlier);
    json.End(']');
    json.End('}');
    json.Key("coverage");
    WriteGrid(&json, camera.coverage);
    json.Key("projection_sigma");
    WriteGrid(&json, camera.projection_sigma);
    if (camera.projection_sigma_via_extrinsic.values.size() > 0) {
      json.Key("projection_sigma_via_extrinsic");
      WriteGrid(&json, camera.projection_sigma_via_extrinsic);
    }
    json.End('}');
  }
  json.End(']');
  json.Key("images").Begin('[');
  for (const ImageReport& image : result.images) {
    json.Begin('{');
    json.Key("stem").String(image.stem);
    json.Key("camera").Number(image.camera);
    json.Key("file").String(image.image_path);
    json.Key("status").String(ImageStatus(image));
    json.Key("reason").String(image.reason);
    json.Key("corners").Number(image.num_corners);
    json.Key("inliers").Number(image.num_inliers);
    json.Key("coverage").Number(image.coverage);
    json.Key("rms_px").Number(image.rms_px);
    json.Key("flipped_180").Bool(image.flipped_180);
    json.End('}');
  }
  json.End(']');
  json.Key("has_extrinsic").Bool(result.has_extrinsic);
  if (result.has_extrinsic) {
    json.Key("extrinsic").Begin('{');
    const Eigen::Matrix4d T = result.T_C1_C0.Matrix();
    json.Key("T_C1_C0").Begin('[');
    for (int i = 0; i < 4; ++i) json.Numbers({T(i, 0), T(i, 1), T(i, 2), T(i, 3)});
    json.End(']');
    const Eigen::Vector3d phi = LogQuaternion(result.T_C1_C0.rotation());
    json.Key("rotation_vector_deg")
        .Numbers({phi.x() * kRadToDeg, phi.y() * kRadToDeg, phi.z() * kRadToDeg});
    json.Key("rotation_angle_deg").Number(phi.norm() * kRadToDeg);
    json.Key("translation_m")
        .Numbers({result.T_C1_C0.translation().x(), result.T_C1_C0.translation().y(),
                  result.T_C1_C0.translation().z()});
    json.Key("rotation_sigma_deg")
        .Numbers({result.rotation_sigma_deg.x(), result.rotation_sigma_deg.y(),
                  result.rotation_sigma_deg.z()});
    json.Key("translation_sigma_mm")
        .Numbers({result.translation_sigma_mm.x(), result.translation_sigma_mm.y(),
                  result.translation_sigma_mm.z()});
    json.End('}');
  }
  json.End('}');
  return json.str();
}

namespace {

std::filesystem::path ReportScript(const OutputOptions& options) {
  return options.report_script.empty() ? io::FindReportScript("calibration_report.py")
                                       : std::filesystem::path(options.report_script);
}

std::string ReportPython(const OutputOptions& options) {
  return options.python.empty() ? io::DefaultPython() : options.python;
}

constexpr char kReportSkipHint[] = "set --report_script, or run with --report=false";

}  // namespace

std::string CalibrationReportProblem(const OutputOptions& options) {
  if (!options.report) return "";
  return io::ReportToolsProblem(ReportScript(options), ReportPython(options), kReportSkipHint);
}

std::string RenderReportHtml(const CalibrationResult& result, const OutputOptions& options) {
  return io::RenderHtmlReport(ReportJson(result), ReportScript(options), ReportPython(options),
                              kReportSkipHint);
}

void WriteCalibrationOutputs(const CalibrationResult& result, const std::filesystem::path& out_dir,
                             const OutputOptions& options) {
  // Everything in memory first: a failure here leaves OUT untouched.
  const io::Camchain camchain = MakeCamchain(result);
  const std::string residuals = ResidualsCsv(result);
  const std::string corners = CornersVnl(result, options.set_dir);
  const std::string opencv = options.opencv ? OpencvCalibrationYaml(result) : "";
  const std::string report = options.report ? RenderReportHtml(result, options) : "";
  // WriteCamchain validates before it writes, so it goes first.
  io::WriteCamchain(out_dir / "camchain.yaml", camchain);
  io::WriteFileAtomically(out_dir / "residuals.csv", residuals);
  io::WriteFileAtomically(out_dir / "corners.vnl", corners);
  if (options.opencv) io::WriteFileAtomically(out_dir / "camchain_opencv.yml", opencv);
  if (options.report) io::WriteFileAtomically(out_dir / "report.html", report);
}

std::string SummarizeCalibration(const CalibrationResult& result) {
  std::ostringstream out;
  out << "model " << ToString(result.options.models) << ", board " << result.board.cols << "x"
      << result.board.rows << " (" << result.board.square_size * 1000.0 << " mm)\n";
  for (int c = 0; c < 2; ++c) {
    int images = 0, found = 0, used = 0;
    for (const ImageReport& image : result.images) {
      if (image.camera != c) continue;
      ++images;
      found += image.found;
      used += image.used;
    }
    if (images == 0) continue;
    const CameraResult& camera = result.cameras[c];
    out << kCameraLabel[c] << ": " << images << " images, " << found << " boards found, " << used
        << " used, " << found - used << " rejected";
    if (camera.calibrated) {
      const Eigen::VectorXd& p = camera.intrinsics.params;
      const Eigen::VectorXd& s = camera.sigma;
      out << "; RMS " << io::FormatFixed(camera.rms_px, 3) << " px, " << camera.num_outliers
          << " outlier corners\n  fx " << io::FormatFixed(p[0], 2) << " +- "
          << io::FormatFixed(s[0], 2) << ", fy " << io::FormatFixed(p[1], 2) << " +- "
          << io::FormatFixed(s[1], 2) << ", cx " << io::FormatFixed(p[2], 2) << " +- "
          << io::FormatFixed(s[2], 2) << ", cy " << io::FormatFixed(p[3], 2) << " +- "
          << io::FormatFixed(s[3], 2) << " px";
    }
    out << "\n";
  }
  if (result.has_extrinsic) {
    const Eigen::Vector3d phi = LogQuaternion(result.T_C1_C0.rotation()) * kRadToDeg;
    const Eigen::Vector3d& t = result.T_C1_C0.translation();
    out << "T_C1_C0 (" << result.num_pairs_used << " pairs): rotation ["
        << io::FormatFixed(phi.x(), 3) << ", " << io::FormatFixed(phi.y(), 3) << ", "
        << io::FormatFixed(phi.z(), 3) << "] deg +- ["
        << io::FormatFixed(result.rotation_sigma_deg.x(), 3) << ", "
        << io::FormatFixed(result.rotation_sigma_deg.y(), 3) << ", "
        << io::FormatFixed(result.rotation_sigma_deg.z(), 3) << "], translation ["
        << io::FormatFixed(t.x() * 1000, 2) << ", " << io::FormatFixed(t.y() * 1000, 2) << ", "
        << io::FormatFixed(t.z() * 1000, 2) << "] mm +- ["
        << io::FormatFixed(result.translation_sigma_mm.x(), 2) << ", "
        << io::FormatFixed(result.translation_sigma_mm.y(), 2) << ", "
        << io::FormatFixed(result.translation_sigma_mm.z(), 2) << "]\n";
  }
  if (result.sigma_inflation_clusters > 0) {
    // Shown always: a factor near 1 says the views' errors were independent, as the model takes.
    const std::array<double, 4>& k = result.sigma_inflation;
    std::string parts;
    for (int c = 0; c < 2; ++c)
      if (result.cameras[c].calibrated)
        parts += std::string(parts.empty() ? "" : ", ") + "x" + io::FormatFixed(k[c], 2) + " " +
                 kCameraLabel[c] + " intrinsics";
    if (result.has_extrinsic)
      parts += ", x" + io::FormatFixed(k[2], 2) + " / x" + io::FormatFixed(k[3], 2) +
               " T_C1_C0 rotation / translation";
    out << "sigmas include the spread over the " << result.sigma_inflation_clusters
        << " stems (errors shared by a view's corners), up to " << parts
        << " over the corner-noise model\n";
  }
  for (const std::string& warning : result.warnings) out << "warning: " << warning << "\n";
  return out.str();
}

}  // namespace dualspec::calib
