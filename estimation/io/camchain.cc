#include "estimation/io/camchain.h"

#include "estimation/models/camera/camera.h"

#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <set>

#include "estimation/io/error.h"
#include "estimation/io/numbers.h"
#include "estimation/io/yaml_util.h"

namespace dualspec::io {
namespace {

// Keys this module reads or deliberately drops; anything else numeric goes to the extras.
const std::set<std::string> kCameraKeys = {"camera_model",      "intrinsics",   "distortion_model",
                                           "distortion_coeffs", "resolution",   "T_cn_cnm1",
                                           "rostopic",          "cam_overlaps", "spectrum"};

bool IsKnownSpectrum(const std::string& spectrum) {
  return spectrum == "visible" || spectrum == "thermal";
}

constexpr double kMaxDistortionCoefficient = 1e6;
// A longer baseline (m) between two cameras of the rig is warned about.
constexpr double kSuspectBaselineM = 1.0;

constexpr char kSupportedModels[] =
    "dualspec supports camera_model pinhole with distortion_model radtan or equidistant "
    "(Kalibr pinhole-radtan, pinhole-equi); recalibrate with one of those";

bool DistortionCountValid(CameraModelType model, size_t n) {
  return model == CameraModelType::kPinholeRadtan ? (n == 4 || n == 5) : n == 4;
}

const char* DistortionLayout(CameraModelType model) {
  return model == CameraModelType::kPinholeRadtan
             ? "radtan takes [k1, k2, p1, p2] or [k1, k2, p1, p2, k3]"
             : "equidistant takes [k1, k2, k3, k4]";
}

const char* DistortionName(CameraModelType model) {
  return model == CameraModelType::kPinholeRadtan ? "radtan" : "equidistant";
}

// "cam12" -> 12; -1 for anything else (including "cam01", which would make numbering ambiguous).
int CameraIndex(const std::string& key) {
  if (key.size() < 4 || key.compare(0, 3, "cam") != 0) return -1;
  const std::string digits = key.substr(3);
  if (digits.size() > 1 && digits.front() == '0') return -1;
  int64_t index = 0;
  if (ParseInt64(digits, &index) != ParseStatus::kOk || digits.front() == '+' ||
      digits.front() == '-' || index > 1000)
    return -1;
  return static_cast<int>(index);
}

void ReadExtra(const YamlNode& value, const std::string& key, CamchainExtras* extras) {
  const YAML::Node& raw = value.raw();
  double number = 0.0;
  if (raw.IsScalar() && ParseDouble(raw.Scalar(), &number) == ParseStatus::kOk) {
    extras->scalars[key] = number;
    return;
  }
  if (raw.IsSequence() && raw.size() > 0) {
    std::vector<double> numbers;
    for (size_t i = 0; i < raw.size(); ++i) {
      if (!raw[i].IsScalar() || ParseDouble(raw[i].Scalar(), &number) != ParseStatus::kOk) break;
      numbers.push_back(number);
    }
    if (numbers.size() == raw.size()) {
      extras->lists[key] = numbers;
      return;
    }
  }
  VLOG(1) << value.file() << ":" << value.line() << ": ignoring " << value.key_path()
          << " (not a number or a list of numbers)";
}

CameraIntrinsics ReadCamera(const YamlNode& cam, CamchainExtras* extras) {
  CameraIntrinsics camera;

  const YamlNode model = cam.Get("camera_model", "add camera_model: pinhole");
  if (model.AsString() != "pinhole")
    model.Fail("unsupported camera_model '" + model.AsString() + "'", kSupportedModels);

  const YamlNode intrinsics = cam.Get("intrinsics", "add intrinsics: [fx, fy, cx, cy] in pixels");
  const std::vector<double> k = intrinsics.AsDoubles();
  if (k.size() != 4) {
    intrinsics.Fail("expected 4 values [fx, fy, cx, cy], found " + std::to_string(k.size()),
                    "write intrinsics: [fx, fy, cx, cy] in pixels");
  }
  if (!(k[0] > 0.0 && k[1] > 0.0)) {
    intrinsics.Fail("focal lengths must be positive (fx = " + FormatDouble(k[0]) +
                        ", fy = " + FormatDouble(k[1]) + ")",
                    "write intrinsics: [fx, fy, cx, cy] with fx, fy in pixels");
  }
  // 1e6 px is a field of view of a few milliradians on the largest sensor: beyond it, a unit or
  // typing error (every corner would project far outside the image).
  if (k[0] > 1e6 || k[1] > 1e6 || std::abs(k[2]) > 1e6 || std::abs(k[3]) > 1e6) {
    intrinsics.Fail("intrinsics beyond any camera (fx = " + FormatDouble(k[0]) +
                        ", fy = " + FormatDouble(k[1]) + ", cx = " + FormatDouble(k[2]) +
                        ", cy = " + FormatDouble(k[3]) + "; at most 1e6 px)",
                    "write intrinsics: [fx, fy, cx, cy] in pixels");
  }

  const YamlNode distortion_model =
      cam.Get("distortion_model", "add distortion_model: radtan or equidistant");
  const std::string distortion_name = distortion_model.AsString();
  if (distortion_name == "radtan") {
    camera.model = CameraModelType::kPinholeRadtan;
  } else if (distortion_name == "equidistant") {
    camera.model = CameraModelType::kPinholeEquidistant;
  } else {
    distortion_model.Fail("unsupported distortion_model '" + distortion_name + "'",
                          kSupportedModels);
  }

  const YamlNode coeffs_node = cam.Get(
      "distortion_coeffs", std::string("add distortion_coeffs: ") + DistortionLayout(camera.model));
  const std::vector<double> coeffs = coeffs_node.AsDoubles();
  if (!DistortionCountValid(camera.model, coeffs.size())) {
    coeffs_node.Fail(
        std::to_string(coeffs.size()) + " coefficients for distortion_model " + distortion_name,
        DistortionLayout(camera.model));
  }
  // Real lenses stay far below this (|k| of a few; a poorly observed k3 of a narrow lens can
  // reach thousands): beyond it a typing error or a corrupt file.
  for (size_t i = 0; i < coeffs.size(); ++i) {
    if (std::abs(coeffs[i]) > kMaxDistortionCoefficient)
      coeffs_node.Fail("coefficient " + std::to_string(i + 1) + " is " + FormatDouble(coeffs[i]) +
                           ", beyond any lens (at most " + FormatDouble(kMaxDistortionCoefficient) +
                           " in magnitude)",
                       DistortionLayout(camera.model));
  }

  const YamlNode resolution = cam.Get("resolution", "add resolution: [width, height] in pixels");
  const std::vector<int64_t> size = resolution.AsInt64s(2);
  // 30000 px a side is beyond any calibration camera; more is a typing error (and renders fail).
  if (size[0] <= 0 || size[1] <= 0 || size[0] > 30000 || size[1] > 30000) {
    resolution.Fail("image size must be positive and at most 30000 (got " +
                        std::to_string(size[0]) + " x " + std::to_string(size[1]) + ")",
                    "write resolution: [width, height] in pixels");
  }
  camera.width = static_cast<int>(size[0]);
  camera.height = static_cast<int>(size[1]);

  camera.params.resize(static_cast<Eigen::Index>(4 + coeffs.size()));
  for (size_t i = 0; i < 4; ++i) camera.params[static_cast<Eigen::Index>(i)] = k[i];
  for (size_t i = 0; i < coeffs.size(); ++i)
    camera.params[static_cast<Eigen::Index>(4 + i)] = coeffs[i];

  for (const std::string& key : cam.Keys()) {
    if (key == "rostopic") {
      extras->rostopic = cam.Get(key, "").AsString();
    } else if (key == "spectrum") {
      const YamlNode node = cam.Get(key, "");
      extras->spectrum = node.AsString();
      if (!IsKnownSpectrum(extras->spectrum))
        node.Fail("spectrum must be visible or thermal, not '" + extras->spectrum + "'",
                  "write spectrum: visible or spectrum: thermal (or leave the key out)");
    } else if (!kCameraKeys.count(key)) {
      ReadExtra(cam.Get(key, ""), key, extras);
    }
  }
  return camera;
}

}  // namespace

Camchain ReadCamchain(const std::filesystem::path& file) {
  const YamlNode root = YamlNode::LoadFile(file);
  // Cameras are the camN keys; other top-level keys (comments of other tools) are ignored.
  std::vector<int> indices;
  for (const std::string& key : root.Keys()) {
    const int index = CameraIndex(key);
    if (index >= 0) indices.push_back(index);
  }
  std::sort(indices.begin(), indices.end());
  if (indices.empty() || indices.front() != 0) {
    root.Fail("no cam0 entry",
              "a camchain lists its cameras as cam0, cam1, ... (Kalibr layout); "
              "cam0 is the visible camera");
  }
  for (size_t i = 0; i < indices.size(); ++i) {
    if (indices[i] != static_cast<int>(i)) {
      root.Get("cam" + std::to_string(indices[i]), "")
          .Fail("found cam" + std::to_string(indices[i]) + " but no cam" + std::to_string(i),
                "number the cameras cam0, cam1, ... without gaps");
    }
  }

  Camchain camchain;
  CameraRig& rig = camchain.rig;
  for (size_t i = 0; i < indices.size(); ++i) {
    const std::string name = "cam" + std::to_string(i);
    const YamlNode cam = root.Get(name, "");
    cam.Keys();  // must be a mapping
    camchain.extras.emplace_back();
    rig.names.push_back(name);
    rig.cameras.push_back(ReadCamera(cam, &camchain.extras.back()));
    if (i == 0) {
      // Kalibr writes no T_cn_cnm1 for cam0; one that is there has nothing to refer to.
      rig.T_Ci_C0.push_back(SE3d::Identity());
    } else {
      const YamlNode node =
          cam.Get("T_cn_cnm1", "add T_cn_cnm1: the 4x4 transform from cam" + std::to_string(i - 1) +
                                   " to " + name + " coordinates");
      const SE3d T_cn_cnm1 = node.AsTransform();
      if (T_cn_cnm1.translation().stableNorm() > 100.0)
        node.Fail("a baseline of " + FormatDouble(T_cn_cnm1.translation().stableNorm()) +
                      " m is not a camera rig's (at most 100 m)",
                  "write the translation in metres");
      // Legal, but a visible + thermal rig's cameras sit centimetres apart: millimetres given
      // for metres make every later step fail far from here (hand-eye, the simulators).
      if (T_cn_cnm1.translation().stableNorm() > kSuspectBaselineM)
        LOG(WARNING) << node.file().string() << ":" << node.line() << ": " << node.key_path()
                     << ": a baseline of " << FormatFixed(T_cn_cnm1.translation().stableNorm(), 3)
                     << " m; a rig's cameras are usually centimetres apart (a translation in "
                        "millimetres?) — write the translation in metres";
      rig.T_Ci_C0.push_back(T_cn_cnm1 * rig.T_Ci_C0.back());
    }
  }
  return camchain;
}

void WriteCamchain(const std::filesystem::path& file, const Camchain& camchain) {
  const CameraRig& rig = camchain.rig;
  const auto refuse = [&file](const std::string& problem) {
    throw OutputError(file, 0, "refusing to write the camera rig: " + problem,
                      "fix the rig passed to WriteCamchain (this is a bug in the caller)");
  };
  if (rig.cameras.empty()) refuse("it has no cameras");
  if (rig.T_Ci_C0.size() != rig.cameras.size())
    refuse(std::to_string(rig.cameras.size()) + " cameras but " +
           std::to_string(rig.T_Ci_C0.size()) + " transforms T_Ci_C0");
  if (!camchain.extras.empty() && camchain.extras.size() != rig.cameras.size())
    refuse(std::to_string(camchain.extras.size()) + " extras for " +
           std::to_string(rig.cameras.size()) + " cameras");
  const auto [angle0, distance0] = PoseDistance(rig.T_Ci_C0[0], SE3d::Identity());
  if (angle0 > 1e-12 || distance0 > 1e-12) refuse("T_Ci_C0[0] is not the identity");

  for (const CamchainExtras& extras : camchain.extras)
    if (!extras.spectrum.empty() && !IsKnownSpectrum(extras.spectrum))
      refuse("spectrum '" + extras.spectrum + "' is not visible or thermal");
  const bool thermal_first = !camchain.extras.empty() && camchain.extras[0].spectrum == "thermal";

  YamlWriter yaml(file);
  yaml.Comment(std::string("Camera chain, Kalibr camchain layout (docs/formats.md). ") +
               (thermal_first ? "cam0 is the thermal camera (calibrated without a visible one)."
                              : "cam0 is the visible camera C0.") +
               "\nT_cn_cnm1 of camN is T_CN_C(N-1): it maps cam(N-1) coordinates to camN "
               "coordinates.");
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    const CameraIntrinsics& camera = rig.cameras[i];
    const std::string name = "cam" + std::to_string(i);
    const std::string problem = ValidateCameraIntrinsics(camera);
    if (!problem.empty()) refuse(name + ": " + problem);
    for (Eigen::Index k = 4; k < camera.params.size(); ++k)  // the reader's bound
      if (std::abs(camera.params[k]) > kMaxDistortionCoefficient)
        refuse(name + ": distortion coefficient " + std::to_string(k - 3) + " is " +
               FormatDouble(camera.params[k]) + ", beyond the reader's " +
               FormatDouble(kMaxDistortionCoefficient) + " (the lens model does not fit)");
    const std::vector<double> params(camera.params.data(),
                                     camera.params.data() + camera.params.size());

    yaml.Key(0, name);
    if (i > 0)
      yaml.Matrix(1, "T_cn_cnm1", (rig.T_Ci_C0[i] * rig.T_Ci_C0[i - 1].inverse()).Matrix());
    yaml.String(1, "camera_model", "pinhole");
    yaml.Numbers(1, "intrinsics", {params.begin(), params.begin() + 4});
    yaml.String(1, "distortion_model", DistortionName(camera.model));
    yaml.Numbers(1, "distortion_coeffs", {params.begin() + 4, params.end()});
    yaml.Integers(1, "resolution", {camera.width, camera.height});

    if (camchain.extras.empty()) continue;
    const CamchainExtras& extras = camchain.extras[i];
    if (!extras.rostopic.empty()) yaml.String(1, "rostopic", extras.rostopic);
    if (!extras.spectrum.empty()) yaml.String(1, "spectrum", extras.spectrum);
    std::set<std::string> written;
    const auto check_key = [&](const std::string& key) {
      if (kCameraKeys.count(key) || !written.insert(key).second)
        refuse(name + ": extra key '" + key + "' clashes with a camchain key or another extra");
    };
    for (const auto& [key, value] : extras.scalars) {
      check_key(key);
      // Counts (num_views_used: 20, not 20.0).
      if (key.rfind("num_", 0) == 0 && std::abs(value) < 9e15 && value == std::round(value))
        yaml.Integer(1, key, static_cast<int64_t>(value));
      else
        yaml.Number(1, key, value);
    }
    for (const auto& [key, values] : extras.lists) {
      check_key(key);
      yaml.Numbers(1, key, values);
    }
  }
  yaml.Commit();
}

void WriteCamchain(const std::filesystem::path& file, const CameraRig& rig) {
  WriteCamchain(file, Camchain{rig, {}});
}

}  // namespace dualspec::io
