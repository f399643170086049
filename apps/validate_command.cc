// dualspec validate: reads a file or dataset through the validating readers and prints what it
// holds, or the first problem with file and line.
#include <gflags/gflags.h>

#include <filesystem>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "apps/command.h"
#include "apps/common_flags.h"
#include "estimation/io/asl_dataset.h"
#include "estimation/io/board.h"
#include "estimation/io/camchain.h"
#include "estimation/io/error.h"
#include "estimation/io/tum.h"
#include "estimation/models/geometry/angles.h"

DEFINE_string(camchain, "",
              "camchain.yaml (Kalibr layout): validate checks it, handeye takes the rig's "
              "calibration from it");
DEFINE_string(tum, "", "TUM trajectory file to check");

namespace dualspec::app {
namespace {

std::string ModelName(const CameraIntrinsics& c) {
  if (c.model == CameraModelType::kPinholeEquidistant) return "pinhole-equidistant";
  return c.params.size() == 9 ? "pinhole-radtan5" : "pinhole-radtan4";
}

void PrintCamchain(const std::string& path) {
  const io::Camchain chain = io::ReadCamchain(path);
  std::cout << path << ": " << chain.rig.cameras.size() << " camera(s)\n";
  for (size_t i = 0; i < chain.rig.cameras.size(); ++i) {
    const CameraIntrinsics& c = chain.rig.cameras[i];
    const std::string spectrum = i < chain.extras.size() ? chain.extras[i].spectrum : "";
    std::cout << "  cam" << i << (spectrum.empty() ? "" : " (" + spectrum + ")") << ": "
              << ModelName(c) << " " << c.width << "x" << c.height << ", fx=" << c.params[0]
              << " fy=" << c.params[1] << " cx=" << c.params[2] << " cy=" << c.params[3] << "\n";
    if (i > 0) {
      const auto [angle, distance] = PoseDistance(SE3d(), chain.rig.T_Ci_C0[i]);
      std::cout << "        T_C" << i << "_C0: rotation " << angle * kRadToDeg << " deg, baseline "
                << distance * 1000.0 << " mm\n";
    }
  }
}

int Run() {
  int checked = 0;
  if (!FLAGS_dataset.empty()) {
    const io::AslDataset dataset = io::ReadAslDataset(FLAGS_dataset);
    io::CheckGravityAgainstImu(dataset, std::filesystem::path(FLAGS_dataset) / "sensors.yaml");
    if (const std::string gt = io::GroundTruthRotationWarning(dataset); !gt.empty())
      std::cerr << "dualspec validate: warning: " << gt << "\n";
    std::cout << FLAGS_dataset << ": valid ASL dataset\n";
    for (const io::StreamSummary& s : io::SummarizeAslDataset(dataset))
      std::cout << "  " << io::FormatStreamSummary(s) << "\n";
    if (const io::ImuRateCheck rate = io::CheckImuRate(dataset); rate.mismatch) {
      std::cout.flush();
      std::cerr << "dualspec validate: warning: "
                << rate.Warning((std::filesystem::path(FLAGS_dataset) / "sensors.yaml").string())
                << "\n";
    }
    for (const std::string& warning : io::EstimateReadinessWarnings(dataset)) {
      std::cout.flush();
      std::cerr << "dualspec validate: warning: " << warning << "\n";
    }
    ++checked;
  }
  if (!FLAGS_camchain.empty()) {
    PrintCamchain(FLAGS_camchain);
    ++checked;
  }
  if (!FLAGS_board.empty()) {
    const CheckerboardSpec board = io::ReadBoard(FLAGS_board);
    std::cout
        << FLAGS_board << ": checkerboard " << board.cols << "x" << board.rows << " inner corners, "
        << board.square_size * 1000.0 << " mm squares"
        << (board.IsSymmetricUnder180()
                ? " (symmetric under a 180 degree turn: prefer a board whose cols + rows is odd)"
                : "")
        << "\n";
    ++checked;
  }
  if (!FLAGS_tum.empty()) {
    const std::vector<io::StampedPose> poses = io::ReadTum(FLAGS_tum);
    if (poses.empty())  // empty, header or comments only: no trajectory to use
      throw io::InputError(FLAGS_tum, 0, "no poses",
                           "a TUM trajectory has one line 'timestamp tx ty tz qx qy qz qw' per "
                           "pose (seconds, metres, quaternion x, y, z, w)");
    std::cout << FLAGS_tum << ": " << poses.size() << " poses" << std::fixed << std::setprecision(3)
              << ", " << 1e-9 * static_cast<double>(poses.back().t_ns - poses.front().t_ns)
              << " s\n";
    ++checked;
  }
  if (checked == 0) {
    std::cerr << "dualspec validate: nothing to check; give --dataset, --camchain, --board or "
                 "--tum\n";
    return kExitUsage;
  }
  return kExitOk;
}

}  // namespace

DUALSPEC_REGISTER_COMMAND(validate, "validate", "check a dataset, camchain, board.yaml or TUM file",
                          "dualspec validate [--dataset DS] [--camchain FILE] [--board FILE] "
                          "[--tum FILE]\n\nReads each input through the validating readers and "
                          "prints a summary, or the first problem with file and line (exit 2).",
                          {"dataset", "camchain", "board", "tum"}, Run);

}  // namespace dualspec::app
