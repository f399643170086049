#include "estimation/io/handeye.h"

#include <algorithm>
#include <cmath>

#include "estimation/io/csv.h"
#include "estimation/io/error.h"
#include "estimation/io/yaml_util.h"

namespace dualspec::io {
namespace {

std::vector<double> ToList(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

HandEyeTransform ReadTransform(const YamlNode& root, const std::string& key) {
  HandEyeTransform t;
  t.T = root.Get(key, "add " + key + ": the 4x4 transform as a list of 4 rows").AsTransform();
  if (const auto sigma = root.Find("sigma")) {
    if (const auto entry = sigma->Find(key)) {
      if (const auto r = entry->Find("rotation_deg")) {
        const std::vector<double> v = r->AsDoubles(3);
        t.sigma_rotation_deg = Eigen::Vector3d(v[0], v[1], v[2]);
      }
      if (const auto p = entry->Find("translation_mm")) {
        const std::vector<double> v = p->AsDoubles(3);
        t.sigma_translation_mm = Eigen::Vector3d(v[0], v[1], v[2]);
      }
      if ((t.sigma_rotation_deg.array() < 0).any() || (t.sigma_translation_mm.array() < 0).any())
        entry->Fail("negative sigma", "sigmas are 1-sigma values, >= 0");
    }
  }
  return t;
}

/// A CSV text field: no separator, no line break, not empty.
std::string Field(std::string text) {
  std::replace(text.begin(), text.end(), ',', ';');
  std::replace(text.begin(), text.end(), '\n', ' ');
  std::replace(text.begin(), text.end(), '\r', ' ');
  if (text.empty() || text.front() == '#') text.insert(0, "-");
  return text;
}

}  // namespace

HandEyeCalibration ReadHandEye(const std::filesystem::path& file) {
  const YamlNode root = YamlNode::LoadFile(file);
  HandEyeCalibration c;
  // setup is ours; a file without it (the spec's keys only, another tool's) is told by its keys.
  if (const auto setup = root.Find("setup")) {
    const std::string name = setup->AsString();
    if (name == "eye_in_hand") {
      c.eye_in_hand = true;
    } else if (name == "eye_to_hand") {
      c.eye_in_hand = false;
    } else {
      setup->Fail("unknown setup '" + name + "'", "write setup: eye_in_hand or eye_to_hand");
    }
  } else {
    c.eye_in_hand = !root.Has("T_B_C0");
  }
  c.camera0 = ReadTransform(root, c.Camera0Key());
  c.board = ReadTransform(root, c.BoardKey());
  c.has_camera1 = root.Has(c.Camera1Key());
  if (c.has_camera1) c.camera1 = ReadTransform(root, c.Camera1Key());
  if (root.Has("T_C1_C0")) c.T_C1_C0 = ReadTransform(root, "T_C1_C0");
  if (const auto includes = root.Find("sigma_includes")) {
    std::string text = includes->AsString();
    if (text != "none") {
      for (size_t start = 0; start <= text.size();) {
        const size_t comma = std::min(text.find(',', start), text.size());
        std::string item = text.substr(start, comma - start);
        item.erase(0, item.find_first_not_of(' '));
        item.erase(item.find_last_not_of(' ') + 1);
        if (!item.empty()) c.sigma_includes.push_back(item);
        start = comma + 1;
      }
    }
  }
  if (const auto rms = root.Find("residual_rms_px")) {
    const std::vector<YamlNode> v = rms->IsSequence() ? rms->Elements() : std::vector<YamlNode>{};
    const size_t cameras = c.has_camera1 ? 2 : 1;
    if (v.size() != cameras)
      rms->Fail(
          "expected " + std::to_string(cameras) + " value(s), found " + std::to_string(v.size()),
          c.has_camera1 ? "write residual_rms_px: [cam0, cam1] (null for a camera not used)"
                        : "write residual_rms_px: [cam0] (the file has no second camera)");
    for (size_t i = 0; i < v.size(); ++i) {
      if (v[i].IsNull()) continue;  // stays NaN: not used
      c.residual_rms_px[static_cast<Eigen::Index>(i)] = v[i].AsDouble();
      if (c.residual_rms_px[static_cast<Eigen::Index>(i)] < 0.0)
        v[i].Fail("negative RMS", "write the reprojection RMS in pixels (>= 0)");
    }
    if (std::isnan(c.residual_rms_px.x()) && std::isnan(c.residual_rms_px.y()))
      rms->Fail("no camera has a value", "write the RMS of at least one camera used");
  }
  if (const auto n = root.Find("num_poses")) {
    c.num_poses = n->AsInt();
    if (c.num_poses < 0) n->Fail("negative pose count", "write the number of poses used");
  }
  if (const auto robot = root.Find("robot_sigma")) {
    if (const auto r = robot->Find("rotation_deg")) c.robot_sigma_rotation_deg = r->AsDouble();
    if (const auto p = robot->Find("translation_mm")) c.robot_sigma_translation_mm = p->AsDouble();
    if (const auto e = robot->Find("estimated")) {
      const std::string text = e->AsString();  // YAML 1.1 booleans, as other tools write them
      c.robot_sigma_estimated = text == "true" || text == "True" || text == "TRUE" ||
                                text == "yes" || text == "Yes" || text == "on";
    }
  }
  return c;
}

void WriteHandEye(const std::filesystem::path& file, const HandEyeCalibration& c) {
  YamlWriter yaml(file);
  yaml.Comment("dualspec hand-eye calibration (docs/handeye.md). T_A_B maps B coordinates to A.");
  yaml.String(0, "setup", c.eye_in_hand ? "eye_in_hand" : "eye_to_hand");
  yaml.Matrix(0, c.Camera0Key(), c.camera0.T.Matrix());
  if (c.has_camera1) yaml.Matrix(0, c.Camera1Key(), c.camera1.T.Matrix());
  yaml.Matrix(0, c.BoardKey(), c.board.T.Matrix());
  if (c.T_C1_C0) {
    yaml.Comment("T_C1_C0 as refined here (T_" + std::string(c.eye_in_hand ? "E" : "B") +
                 "_C1 is chained through it, not through the camchain's)");
    yaml.Matrix(0, "T_C1_C0", c.T_C1_C0->T.Matrix());
  }
  yaml.Comment(
      "1-sigma: rotation (deg) of phi with R_true = R Exp(phi), translation (mm), per axis");
  yaml.Key(0, "sigma");
  const auto sigma = [&](const std::string& key, const HandEyeTransform& t) {
    yaml.Key(1, key);
    yaml.Numbers(2, "rotation_deg", ToList(t.sigma_rotation_deg));
    yaml.Numbers(2, "translation_mm", ToList(t.sigma_translation_mm));
  };
  sigma(c.Camera0Key(), c.camera0);
  if (c.has_camera1) sigma(c.Camera1Key(), c.camera1);
  sigma(c.BoardKey(), c.board);
  if (c.T_C1_C0) sigma("T_C1_C0", *c.T_C1_C0);
  std::string includes;
  for (const std::string& item : c.sigma_includes)
    includes += (includes.empty() ? "" : ", ") + item;
  yaml.String(0, "sigma_includes", includes.empty() ? "none" : includes);
  // A camera whose images were not used is null (a 0 would read as a perfect fit); a file without
  // any fit (the simulator's truth) has no key.
  const auto rms = [&](int i) -> std::optional<double> {
    const double value = c.residual_rms_px[i];
    return std::isnan(value) ? std::nullopt : std::optional<double>(value);
  };
  std::vector<std::optional<double>> values = {rms(0)};
  if (c.has_camera1) values.push_back(rms(1));
  if (rms(0) || rms(1)) yaml.NumbersOrNull(0, "residual_rms_px", values);
  yaml.Integer(0, "num_poses", c.num_poses);
  yaml.Key(0, "robot_sigma");
  yaml.Number(1, "rotation_deg", c.robot_sigma_rotation_deg);
  yaml.Number(1, "translation_mm", c.robot_sigma_translation_mm);
  yaml.Bool(1, "estimated", c.robot_sigma_estimated);
  yaml.Commit();
}

void WriteHandEyePoseReport(const std::filesystem::path& file,
                            const std::vector<HandEyePoseRow>& rows) {
  CsvWriter csv(file,
                "#stem,used,num_views,rms_px,robot_correction_deg,robot_correction_mm,reason");
  for (const HandEyePoseRow& row : rows) {
    csv.Text(Field(row.stem));
    csv.Int(row.used ? 1 : 0);
    csv.Int(row.num_views);
    csv.Double(row.rms_px);
    csv.Double(row.robot_correction_deg);
    csv.Double(row.robot_correction_mm);
    csv.Text(Field(row.reason.empty() ? "-" : row.reason));
    csv.EndRow();
  }
  csv.Commit();
}

}  // namespace dualspec::io
