// dualspec simulate-calib: renders a calibration image set with ground truth
// (docs/simulate-calib.md) from given or built-in cameras, a board and a pose distribution, for
// tests and for planning a campaign (how much of the frames the boards cover, what the thermal
// camera makes of them).
#include <gflags/gflags.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <stdexcept>
#include <string>
#include <vector>

#include "apps/command.h"
#include "apps/common_flags.h"
#include "calib/detect/image_set.h"
#include "calib/render/board_renderer.h"
#include "estimation/io/board.h"
#include "estimation/io/camchain.h"
#include "estimation/io/output_set.h"

// Flags of this command carry a sim_ prefix: gflags names are global to the tool.
DEFINE_string(sim_camchain, "",
              "camchain.yaml of the true cameras (cam0 visible, optional cam1 thermal); empty: "
              "built-in 640x480 visible + the --sim_thermal camera");
DEFINE_string(sim_thermal, "160x120", "built-in thermal camera: 160x120, 80x60 or none");
DEFINE_string(sim_board, "", "board.yaml; empty: 9x6 inner corners, 40 mm squares");
DEFINE_int32(sim_pairs, 40, "number of views (image pairs)");
DEFINE_double(sim_min_distance, 0.0,
              "closest board distance, m (0: the board spans ~90% of the narrower camera)");
DEFINE_double(sim_max_distance, 0.0,
              "farthest board distance, m (0: the board spans ~65% of the narrower camera)");
DEFINE_double(sim_min_coverage, 0.45,
              "every board fully in view covers at least this fraction of each frame (the "
              "measure of calibrate --min_coverage); 0: no requirement");
DEFINE_double(sim_max_tilt_deg, 45.0, "largest angle between board normal and viewing ray, deg");
DEFINE_double(sim_max_roll_deg, 180.0, "board turned about its normal by up to +- this, deg");
DEFINE_double(sim_partial_fraction, 0.0, "fraction of views with the board partly out of view");
DEFINE_double(sim_visible_blur, 0.6, "visible PSF sigma, px");
DEFINE_double(sim_visible_noise, 2.0, "visible noise sigma, grey levels (8-bit scale)");
DEFINE_double(sim_thermal_blur, 0.8, "thermal PSF sigma, px");
DEFINE_double(sim_thermal_noise, 4.0, "thermal noise sigma, raw counts");
DEFINE_double(sim_thermal_contrast, 120.0,
              "warm minus cold squares at the board's hot spot, counts");
DEFINE_double(sim_column_noise, 2.0, "thermal fixed-pattern column noise sigma, counts");
DEFINE_double(sim_heating, 0.4,
              "uneven heating, 0..1: share of the checker contrast that fades from the board's "
              "hot centre towards its edges");
DEFINE_double(sim_vignetting, 0.2,
              "brightness (thermal: contrast) lost at the image corners, 0..1");
DEFINE_bool(sim_inverted, false, "thermal polarity inverted: the board's dark squares look bright");
DEFINE_int32(sim_thermal_bits, 8, "thermal image depth: 8 or 16");
DEFINE_bool(sim_thermal_raw, false, "thermal: write raw counts instead of automatic gain (16 bit)");
DEFINE_string(sim_image_format, "png", "image files: png, tif, tiff or pgm");
DEFINE_int32(sim_oversample, 0, "rendering resolution per pixel side, 1..8 (0: from the blur)");

namespace dualspec::app {
namespace {

namespace fs = std::filesystem;

int Usage(const std::string& problem) { return UsageError("simulate-calib", problem); }

// min / median / max of a list, as text.
std::string Spread(std::vector<double> values, double scale, const char* unit) {
  if (values.empty()) return "-";
  std::sort(values.begin(), values.end());
  char text[96];
  std::snprintf(text, sizeof(text), "%.0f / %.0f / %.0f%s", scale * values.front(),
                scale * values[values.size() / 2], scale * values.back(), unit);
  return text;
}

int Run() {
  if (FLAGS_out.empty()) return Usage("--out is required (the set's folder)");
  if (const std::string problem = OutFolderProblem(FLAGS_out); !problem.empty())
    return Usage(problem);
  if (const std::string problem = SimulatedSetOutProblem(FLAGS_out); !problem.empty())
    return Usage(problem);
  calib::CalibrationSetSimulation sim;
  if (!FLAGS_sim_camchain.empty()) {
    sim.rig = io::ReadCamchain(FLAGS_sim_camchain).rig;
    if (sim.rig.cameras.size() > 2) {
      return Usage("--sim_camchain has " + std::to_string(sim.rig.cameras.size()) +
                   " cameras; a calibration set holds cam0 (visible) and cam1 (thermal)");
    }
  } else if (FLAGS_sim_thermal == "160x120" || FLAGS_sim_thermal == "80x60" ||
             FLAGS_sim_thermal == "none") {
    sim.rig = calib::DefaultSimulationRig(
        FLAGS_sim_thermal == "none" ? 0 : (FLAGS_sim_thermal == "80x60" ? 80 : 160));
  } else {
    return Usage("--sim_thermal must be 160x120, 80x60 or none (got '" + FLAGS_sim_thermal + "')");
  }
  sim.board =
      FLAGS_sim_board.empty() ? CheckerboardSpec{9, 6, 0.04} : io::ReadBoard(FLAGS_sim_board);

  calib::SensorModel visible = calib::DefaultVisibleSensor();
  visible.blur_sigma_px = FLAGS_sim_visible_blur;
  visible.noise_sigma = FLAGS_sim_visible_noise;
  visible.vignetting = FLAGS_sim_vignetting;
  calib::SensorModel thermal = calib::DefaultThermalSensor();
  thermal.blur_sigma_px = FLAGS_sim_thermal_blur;
  thermal.noise_sigma = FLAGS_sim_thermal_noise;
  thermal.square_contrast_counts = FLAGS_sim_thermal_contrast;
  thermal.column_noise_sigma = FLAGS_sim_column_noise;
  thermal.heating_unevenness = FLAGS_sim_heating;
  thermal.vignetting = FLAGS_sim_vignetting;
  thermal.inverted_polarity = FLAGS_sim_inverted;
  thermal.bit_depth = FLAGS_sim_thermal_raw ? 16 : FLAGS_sim_thermal_bits;
  thermal.agc = !FLAGS_sim_thermal_raw;
  sim.sensors = {visible};
  if (sim.rig.cameras.size() == 2) sim.sensors.push_back(thermal);

  for (const std::string& flag_problem :
       {FlagOutsideRange("sim_min_distance", FLAGS_sim_min_distance, 0.05, 100.0, "m", true),
        FlagOutsideRange("sim_max_distance", FLAGS_sim_max_distance, 0.05, 100.0, "m", true),
        SimNoiseProblem(),
        FlagOutsideRange("sim_column_noise", FLAGS_sim_column_noise, 0.0, 65535.0, "counts"),
        FlagOutsideRange("sim_thermal_contrast", FLAGS_sim_thermal_contrast, 1.0, 65535.0,
                         "counts")})
    if (!flag_problem.empty()) return Usage(flag_problem);
  sim.poses.min_distance = FLAGS_sim_min_distance;
  sim.poses.max_distance = FLAGS_sim_max_distance;
  sim.poses.max_tilt_deg = FLAGS_sim_max_tilt_deg;
  sim.poses.min_coverage = FLAGS_sim_min_coverage;
  sim.poses.max_roll_deg = FLAGS_sim_max_roll_deg;
  sim.poses.partial_fraction = FLAGS_sim_partial_fraction;
  sim.num_pairs = FLAGS_sim_pairs;
  sim.seed = FLAGS_seed;
  sim.image_extension = FLAGS_sim_image_format;
  sim.oversample = FLAGS_sim_oversample;
  const std::string problem = sim.Validate();
  if (!problem.empty()) return Usage(problem);

  const fs::path out = FLAGS_out;
  std::vector<calib::SimulatedView> views;
  try {
    // All or nothing; a re-run replaces the whole set (no images of a larger earlier one stay).
    io::OutputSet outputs(out, calib::SimulatedSetFiles());
    views = calib::WriteSimulatedCalibrationSet(sim, outputs.dir(), [](int done, int total) {
      if (done % 10 == 0 || done == total)
        std::cerr << "rendered " << done << "/" << total << " views\n";
    });
    outputs.Commit();
  } catch (const std::invalid_argument& e) {
    return Usage(e.what());
  }

  // What the set holds, so that a campaign can be judged before going out.
  std::printf("%s: %zu views of a %dx%d board (%.0f mm squares), seed %llu\n", out.string().c_str(),
              views.size(), sim.board.cols, sim.board.rows, 1000.0 * sim.board.square_size,
              static_cast<unsigned long long>(sim.seed));
  std::vector<double> distances;
  for (const calib::SimulatedView& v : views) {
    distances.push_back(
        (v.T_C0_K * Eigen::Vector3d(0.5 * (sim.board.cols - 1) * sim.board.square_size,
                                    0.5 * (sim.board.rows - 1) * sim.board.square_size, 0.0))
            .norm());
  }
  std::printf("  board distance from cam0 (min / median / max): %s\n",
              Spread(distances, 1000.0, " mm").c_str());
  for (size_t cam = 0; cam < sim.rig.cameras.size(); ++cam) {
    const CameraIntrinsics& c = sim.rig.cameras[cam];
    std::vector<double> coverage;
    int in_view = 0;
    for (const calib::SimulatedView& v : views) {
      in_view += v.fully_in_view[cam];
      calib::BoardObservation obs;
      obs.corners = v.corners[cam];
      obs.image_width = c.width;
      obs.image_height = c.height;
      coverage.push_back(calib::MeasureCoverage(obs).coverage);
    }
    std::printf("  %s (%s) %dx%d: board fully in view in %d of %zu, coverage %s\n",
                calib::CameraFolder(static_cast<int>(cam)), sim.rig.names[cam].c_str(), c.width,
                c.height, in_view, views.size(), Spread(coverage, 100.0, "%").c_str());
  }
  std::printf("  truth: %s/truth/{camchain.yaml,poses.csv,corners.csv,views.csv}\n",
              out.string().c_str());
  return kExitOk;
}

}  // namespace

DUALSPEC_REGISTER_COMMAND(
    simulate_calib, "simulate-calib", "render a visible + thermal calibration image set with truth",
    "dualspec simulate-calib --out SET [--sim_camchain FILE | --sim_thermal 160x120|80x60|none]\n"
    "    [--sim_board board.yaml] [--sim_pairs 40] [--seed 1] [sensor and pose flags]\n\n"
    "Renders SET/visible/<stem>.png, SET/thermal/<stem>.png and SET/board.yaml, the input of\n"
    "`dualspec calibrate`, and the ground truth in SET/truth/: camchain.yaml (true cameras and\n"
    "T_C1_C0), poses.csv (T_C0_K per stem), corners.csv (the exact projections of every corner)\n"
    "and views.csv (board fully in view or not). Each pixel integrates the board over its area\n"
    "through the true distortion model; then PSF blur, vignetting, noise and, for the thermal\n"
    "camera, low contrast, an unevenly heated board, column noise, automatic gain and optional\n"
    "inverted polarity or 16-bit raw output (docs/simulate-calib.md).",
    {"out",
     "seed",
     "sim_camchain",
     "sim_thermal",
     "sim_board",
     "sim_pairs",
     "sim_min_distance",
     "sim_max_distance",
     "sim_min_coverage",
     "sim_max_tilt_deg",
     "sim_max_roll_deg",
     "sim_partial_fraction",
     "sim_visible_blur",
     "sim_visible_noise",
     "sim_thermal_blur",
     "sim_thermal_noise",
     "sim_thermal_contrast",
     "sim_column_noise",
     "sim_heating",
     "sim_vignetting",
     "sim_inverted",
     "sim_thermal_bits",
     "sim_thermal_raw",
     "sim_image_format",
     "sim_oversample"},
    [] { return Run(); });

}  // namespace dualspec::app
