// Calibration image sets: listing and pairing by stem, input errors, detection over a set in
// parallel with progress and reasons, coverage and the summary line.
#include "calib/detect/image_set.h"

#include <gtest/gtest.h>

#include <fstream>
#include <mutex>
#include <opencv2/imgcodecs.hpp>

#include "calib/render/board_renderer.h"
#include "estimation/io/board.h"
#include "estimation/io/error.h"
#include "tests/test_support.h"

namespace dualspec::calib {
namespace {

void Touch(const std::filesystem::path& file, const std::string& bytes = "x") {
  std::filesystem::create_directories(file.parent_path());
  std::ofstream(file, std::ios::binary) << bytes;
}

TEST(ImageSet, PairsByStemAndReportsUnpairedStems) {
  const std::filesystem::path dir = testing::ScratchDir("set");
  io::WriteBoard(dir / "board.yaml", CheckerboardSpec{9, 6, 0.025});
  for (const char* name : {"a.png", "b.PNG", "c.tif", "only_visible.jpg"})
    Touch(dir / "visible" / name);
  for (const char* name : {"a.png", "b.pgm", "c.tiff", "only_thermal.png", "notes.txt"}) {
    Touch(dir / "thermal" / name);
  }
  const ImageSet set = ListImageSet(dir);
  EXPECT_EQ(set.board.cols, 9);
  EXPECT_TRUE(set.has_folder[0] && set.has_folder[1]);
  ASSERT_EQ(set.entries.size(), 5u);
  EXPECT_EQ(set.entries[0].stem, "a");
  EXPECT_EQ(set.entries[1].files[0].filename(), "b.PNG");  // extensions in any case
  EXPECT_EQ(set.entries[1].files[1].filename(), "b.pgm");
  EXPECT_EQ(set.NumPairs(), 3);
  EXPECT_EQ(set.NumImages(0), 4);
  EXPECT_EQ(set.NumImages(1), 4);
  EXPECT_EQ(set.UnpairedStems(0), std::vector<std::string>{"only_visible"});
  EXPECT_EQ(set.UnpairedStems(1), std::vector<std::string>{"only_thermal"});
  ASSERT_EQ(set.ignored_files.size(), 1u);
  EXPECT_EQ(set.ignored_files[0].filename(), "notes.txt");

  // One folder alone is a set too (that camera's intrinsics only).
  std::filesystem::remove_all(dir / "thermal");
  const ImageSet visible_only = ListImageSet(dir);
  EXPECT_FALSE(visible_only.has_folder[1]);
  EXPECT_EQ(visible_only.NumPairs(), 0);
  EXPECT_EQ(visible_only.NumImages(0), 4);
}

TEST(ImageSet, BadSetsThrowInputErrors) {
  const std::filesystem::path dir = testing::ScratchDir("bad");
  EXPECT_THROW(ListImageSet(dir / "missing"), io::InputError);
  // No board.yaml.
  Touch(dir / "visible" / "a.png");
  EXPECT_THROW(ListImageSet(dir), io::InputError);
  // The board can be given instead.
  EXPECT_EQ(ListImageSet(dir, CheckerboardSpec{9, 6, 0.025}).entries.size(), 1u);
  EXPECT_THROW(ListImageSet(dir, CheckerboardSpec{1, 6, 0.025}), io::InputError);
  io::WriteBoard(dir / "board.yaml", CheckerboardSpec{9, 6, 0.025});
  // Two files with one stem in a folder.
  Touch(dir / "visible" / "a.tif");
  try {
    ListImageSet(dir);
    ADD_FAILURE() << "no error for a duplicate stem";
  } catch (const io::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("two images with stem 'a'"), std::string::npos)
        << e.what();
  }
  std::filesystem::remove_all(dir / "visible");
  // Neither folder; a capitalised one is named.
  EXPECT_THROW(ListImageSet(dir), io::InputError);
  Touch(dir / "Visible" / "a.png");
  const auto message = [&] {
    try {
      ListImageSet(dir);
    } catch (const io::InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message().find("found Visible/: the folder names are lower case (visible/)"),
            std::string::npos)
      << message();
  std::filesystem::remove_all(dir / "Visible");
  // A file where a camera's folder belongs: a wrong layout, not a camera left out (it had
  // calibrated the other camera alone, exit 0).
  Touch(dir / "thermal" / "a.png");
  { std::ofstream(dir / "visible") << "x\n"; }
  EXPECT_NE(message().find((dir / "visible").string() + ": is a file, not a folder"),
            std::string::npos)
      << message();
  std::filesystem::remove(dir / "visible");
  std::filesystem::remove_all(dir / "thermal");
  // Folders without images: what they hold instead is named.
  Touch(dir / "visible" / "readme.txt");
  Touch(dir / "visible" / "sub" / "a.png");
  std::filesystem::create_directories(dir / "thermal");
  EXPECT_NE(message().find("no images in visible/ or thermal/; 1 other file(s), e.g. readme.txt; "
                           "visible/ holds 1 folder(s) (e.g. sub/), but images are read from "
                           "visible/ itself"),
            std::string::npos)
      << message();
  // BMP is an image format too.
  Touch(dir / "visible" / "b.bmp");
  EXPECT_EQ(ListImageSet(dir).entries.size(), 1u);
}

/// Four rendered pairs (640x480 visible, 160x120 thermal, 9x6 board) in dir.
std::vector<SimulatedView> WriteFourRenderedPairs(const std::filesystem::path& dir) {
  CalibrationSetSimulation sim;
  sim.rig = DefaultSimulationRig(160);
  sim.board = {9, 6, 0.04};
  sim.sensors = {DefaultVisibleSensor(), DefaultThermalSensor()};
  sim.num_pairs = 4;
  sim.seed = 9;
  return WriteSimulatedCalibrationSet(sim, dir);
}

TEST(ImageSet, DetectsEveryImageInParallelWithReasonsAndProgress) {
  const std::filesystem::path dir = testing::ScratchDir("detect");
  const std::vector<SimulatedView> views = WriteFourRenderedPairs(dir);
  // A thermal image without a partner, a corrupt visible one, and a visible image without a
  // board.
  std::filesystem::copy_file(dir / "thermal" / (views[0].stem + ".png"),
                             dir / "thermal" / "solo.png");
  Touch(dir / "visible" / "broken.png", "not a png");
  cv::imwrite((dir / "visible" / "blank.png").string(), cv::Mat(480, 640, CV_8U, cv::Scalar(77)));

  const ImageSet set = ListImageSet(dir);
  EXPECT_EQ(set.NumPairs(), 4);
  EXPECT_EQ(set.UnpairedStems(1), std::vector<std::string>{"solo"});
  ImageSetDetectionOptions options;
  options.camera[1].polarity = Polarity::kNormal;
  options.num_threads = 2;
  std::vector<int> done;
  std::mutex mutex;
  options.progress = [&](const DetectionProgress& p) {
    std::lock_guard<std::mutex> lock(mutex);  // the callback is serialised; check it is
    done.push_back(p.done);
    EXPECT_EQ(p.total, 11);
    EXPECT_NE(p.last, nullptr);
  };
  const std::vector<BoardObservation> observations = DetectImageSet(set, options);
  ASSERT_EQ(observations.size(), 11u);
  ASSERT_EQ(done.size(), 11u);
  for (size_t i = 0; i < done.size(); ++i) EXPECT_EQ(done[i], static_cast<int>(i + 1));
  // Ordered by stem, visible before thermal.
  for (size_t i = 1; i < observations.size(); ++i) {
    const auto key = [](const BoardObservation& o) { return std::make_pair(o.stem, o.camera); };
    EXPECT_LT(key(observations[i - 1]), key(observations[i]));
  }
  int found = 0;
  for (const BoardObservation& obs : observations) {
    if (obs.stem == "broken") {
      EXPECT_FALSE(obs.found);
      EXPECT_TRUE(obs.unreadable) << obs.reason;
      EXPECT_NE(obs.reason.find("unreadable image"), std::string::npos) << obs.reason;
    } else if (obs.stem == "blank") {
      EXPECT_FALSE(obs.found);
      EXPECT_FALSE(obs.unreadable);
      EXPECT_NE(obs.reason.find("no board found"), std::string::npos) << obs.reason;
    } else {
      EXPECT_TRUE(obs.found) << obs.image_path << ": " << obs.reason;
      found += obs.found;
      EXPECT_EQ(obs.image_width, obs.camera == 0 ? 640 : 160);
    }
  }
  EXPECT_EQ(found, 9);
  EXPECT_EQ(SummarizeDetections(observations),
            "visible: 4 of 6 boards found, 1 no board found in either polarity, 1 unreadable "
            "image; thermal: 5 of 5 boards found");
}

TEST(ImageSet, AnImageOfAnotherSizeOrABrokenLinkIsNamed) {
  // Another camera's image in visible/ (or a large export): named from its header, not decoded.
  const std::filesystem::path dir = testing::ScratchDir("odd_size");
  const std::vector<SimulatedView> views = WriteFourRenderedPairs(dir);
  // A thermal image (160x120) among the visible ones.
  std::filesystem::copy_file(dir / "thermal" / (views[0].stem + ".png"),
                             dir / "visible" / "odd.png");
  // A broken link with an image's name: listed, and named as unreadable (not skipped).
  std::filesystem::create_symlink(dir / "nowhere.png", dir / "visible" / "ghost.png");
  const std::vector<BoardObservation> observations = DetectImageSet(ListImageSet(dir), {});
  int found = 0;
  bool ghost = false;
  for (const BoardObservation& obs : observations) {
    if (obs.stem == "ghost") {
      ghost = true;
      EXPECT_TRUE(obs.unreadable);
      EXPECT_EQ(obs.reason, "unreadable image (not a file)");
    } else if (obs.stem == "odd") {
      EXPECT_FALSE(obs.found);
      EXPECT_EQ(obs.reason,
                "the image is 160x120, 4 other visible images are 640x480: another camera's image "
                "or a wrong file (not searched)");
    } else {
      found += obs.found;
    }
  }
  EXPECT_EQ(found, 8);  // the thermal original and every other image
  EXPECT_TRUE(ghost);
}

TEST(ImageSet, CoverageOfTheFrame) {
  BoardObservation obs;
  obs.found = true;
  obs.image_width = 200;
  obs.image_height = 100;
  // Corners on a rectangle spanning half the width and half the height.
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) obs.corners.emplace_back(50.0 + 50.0 * c, 25.0 + 25.0 * r);
  }
  const BoardCoverage coverage = MeasureCoverage(obs);
  EXPECT_DOUBLE_EQ(coverage.span_x, 0.5);
  EXPECT_DOUBLE_EQ(coverage.span_y, 0.5);
  EXPECT_NEAR(coverage.hull_area_fraction, 0.25, 1e-9);
  EXPECT_DOUBLE_EQ(coverage.coverage, 0.5);
  EXPECT_EQ(CoverageRejection(obs, 0.4), "");
  EXPECT_EQ(CoverageRejection(obs, 0.6), "board covers 50% of the frame (< 60%)");
  // Just under the limit: a decimal, not "50% (< 50%)".
  EXPECT_EQ(CoverageRejection(obs, 0.503), "board covers 50.0% of the frame (< 50.3%)");
  EXPECT_EQ(CoverageRejection(obs, 0.0), "");
  // The larger extent counts: 30% of the width, 60% of the height.
  BoardObservation tall = obs;
  tall.corners = {{50, 20}, {110, 20}, {50, 80}, {110, 80}};
  EXPECT_DOUBLE_EQ(MeasureCoverage(tall).span_x, 0.3);
  EXPECT_DOUBLE_EQ(MeasureCoverage(tall).coverage, 0.6);
  // Nothing to measure.
  EXPECT_EQ(MeasureCoverage(BoardObservation()).coverage, 0.0);
}

}  // namespace
}  // namespace dualspec::calib
