#include "calib/detect/image_set.h"

#include <glog/logging.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cctype>
#include <cmath>
#include <iomanip>
#include <map>
#include <mutex>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <thread>

#include "estimation/io/board.h"
#include "estimation/io/csv.h"
#include "estimation/io/error.h"

namespace dualspec::calib {

// ---------------------------------------------------------------------------------------------
// Listing

int ImageSet::NumImages(int camera) const {
  return static_cast<int>(
      std::count_if(entries.begin(), entries.end(),
                    [&](const ImageSetEntry& e) { return !e.files[camera].empty(); }));
}

int ImageSet::NumPairs() const {
  return static_cast<int>(std::count_if(entries.begin(), entries.end(),
                                        [](const ImageSetEntry& e) { return e.paired(); }));
}

std::vector<std::string> ImageSet::UnpairedStems(int camera) const {
  std::vector<std::string> stems;
  for (const ImageSetEntry& e : entries) {
    if (!e.files[camera].empty() && e.files[1 - camera].empty()) stems.push_back(e.stem);
  }
  return stems;
}

namespace {

bool IsImageFile(const std::filesystem::path& file) {
  std::string ext = file.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext == ".png" || ext == ".tif" || ext == ".tiff" || ext == ".jpg" || ext == ".jpeg" ||
         ext == ".pgm" || ext == ".bmp";
}

// What the set folder holds instead, for the messages of an empty set: "Visible/" for
// visible/, the sub-folders of a camera folder (images must be directly in it).
std::string WhatIsThereInstead(const std::filesystem::path& set_dir) try {
  std::error_code error;
  std::string found;
  for (int camera = 0; camera < 2; ++camera) {
    const std::string want = CameraFolder(camera);
    const std::filesystem::path folder = set_dir / want;
    if (std::filesystem::is_directory(folder, error)) {
      int subfolders = 0;
      std::string first;
      for (const auto& item : std::filesystem::directory_iterator(folder, error)) {
        if (!item.is_directory(error)) continue;
        if (subfolders++ == 0) first = item.path().filename().string();
      }
      if (subfolders > 0)
        found += "; " + want + "/ holds " + std::to_string(subfolders) + " folder(s) (e.g. " +
                 first + "/), but images are read from " + want + "/ itself";
      continue;
    }
    for (const auto& item : std::filesystem::directory_iterator(set_dir, error)) {
      std::string name = item.path().filename().string();
      std::string lower = name;
      std::transform(lower.begin(), lower.end(), lower.begin(),
                     [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
      if (lower == want && item.is_directory(error))
        found += "; found " + name + "/: the folder names are lower case (" + want + "/)";
    }
  }
  return found;
} catch (const std::filesystem::filesystem_error&) {
  return "";  // only a message's detail: the error it belongs to stands
}

}  // namespace

ImageSet ListImageSet(const std::filesystem::path& set_dir,
                      const std::optional<CheckerboardSpec>& board) {
  std::error_code error;
  if (!std::filesystem::is_directory(set_dir, error)) {
    throw io::InputError(set_dir, 0, "calibration image set not found",
                         "give the folder that holds visible/, thermal/ and board.yaml");
  }
  ImageSet set;
  set.root = set_dir;
  set.board = board ? *board : io::ReadBoard(set_dir / "board.yaml");
  const std::string problem = set.board.Validate();
  if (!problem.empty()) {
    throw io::InputError(set_dir / "board.yaml", 0, problem, "fix the board description");
  }
  std::map<std::string, ImageSetEntry> by_stem;
  for (int camera = 0; camera < 2; ++camera) {
    const std::filesystem::path folder = set_dir / CameraFolder(camera);
    if (!std::filesystem::is_directory(folder, error)) {
      // A file of that name is a wrong layout, not a camera left out.
      if (io::ExistsUnlessABrokenLink(folder))
        throw io::InputError(folder, 0, "is a file, not a folder",
                             std::string("the camera's images go in ") + CameraFolder(camera) +
                                 "/ (a folder; docs/formats.md)");
      continue;
    }
    set.has_folder[camera] = true;
    std::vector<std::filesystem::path> files;
    for (const auto& item : std::filesystem::directory_iterator(folder, error)) {
      std::error_code not_listed;  // a broken link's stat error is its own, not the folder's
      const bool regular = item.is_regular_file(not_listed);
      if (!IsImageFile(item.path())) {
        if (regular) set.ignored_files.push_back(item.path());
        continue;
      }
      // A broken link or a folder with an image's name is listed, so that detection names it
      // ("unreadable image (not a file)") rather than its stem seeming to lack this camera.
      files.push_back(item.path());
    }
    if (error) {
      throw io::InputError(folder, 0, "cannot list the folder (" + error.message() + ")",
                           "check its permissions");
    }
    std::sort(files.begin(), files.end());
    for (const std::filesystem::path& file : files) {
      const std::string stem = file.stem().string();
      ImageSetEntry& entry = by_stem[stem];
      entry.stem = stem;
      if (!entry.files[camera].empty()) {
        throw io::InputError(file, 0,
                             "two images with stem '" + stem + "' (" +
                                 entry.files[camera].filename().string() + " and " +
                                 file.filename().string() + ")",
                             "keep one image per stem and camera; the stem pairs the cameras");
      }
      entry.files[camera] = file;
    }
  }
  if (!set.has_folder[0] && !set.has_folder[1]) {
    throw io::InputError(set_dir, 0,
                         "neither visible/ nor thermal/ found" + WhatIsThereInstead(set_dir),
                         "put the images in SET/visible/<stem>.png and SET/thermal/<stem>.png "
                         "(docs/formats.md)");
  }
  for (auto& [stem, entry] : by_stem) set.entries.push_back(std::move(entry));
  if (set.entries.empty()) {
    std::string ignored;
    if (!set.ignored_files.empty())
      ignored = "; " + std::to_string(set.ignored_files.size()) + " other file(s), e.g. " +
                set.ignored_files.front().filename().string();
    throw io::InputError(
        set_dir, 0, "no images in visible/ or thermal/" + ignored + WhatIsThereInstead(set_dir),
        "image files end in .png, .tif, .tiff, .jpg, .jpeg, .pgm or .bmp");
  }
  return set;
}

// ---------------------------------------------------------------------------------------------
// Detection over a set

ImageSetDetectionOptions::ImageSetDetectionOptions() {
  camera[0].polarity = Polarity::kNormal;
  camera[1].polarity = Polarity::kAuto;
}

std::vector<BoardObservation> DetectImageSet(const ImageSet& set,
                                             const ImageSetDetectionOptions& options) {
  struct Job {
    std::filesystem::path file;
    int camera;
  };
  std::vector<Job> jobs;
  for (const ImageSetEntry& entry : set.entries) {
    for (int camera = 0; camera < 2; ++camera) {
      if (!entry.files[camera].empty()) jobs.push_back({entry.files[camera], camera});
    }
  }
  // An image of another size than its camera's others (another camera's file, a stray export)
  // is named from its header, before decoding: a large one took minutes and gigabytes only to
  // find no board. The size most images of the camera have is the camera's.
  std::vector<std::string> odd_size(jobs.size());
  {
    std::array<std::map<std::pair<int64_t, int64_t>, int>, 2> sizes;
    std::vector<std::pair<int64_t, int64_t>> header(jobs.size(), {0, 0});
    for (size_t i = 0; i < jobs.size(); ++i)
      if (ReadImageHeaderSize(jobs[i].file, &header[i].first, &header[i].second))
        ++sizes[jobs[i].camera][header[i]];
    for (size_t i = 0; i < jobs.size(); ++i) {
      const auto& count = sizes[jobs[i].camera];
      if (header[i].first <= 0 || count.size() < 2) continue;
      const auto common = std::max_element(count.begin(), count.end(),
                                           [](auto& a, auto& b) { return a.second < b.second; });
      if (header[i] == common->first || common->second < 2 * count.at(header[i])) continue;
      odd_size[i] = "the image is " + std::to_string(header[i].first) + "x" +
                    std::to_string(header[i].second) + ", " + std::to_string(common->second) +
                    " other " + (jobs[i].camera == 0 ? "visible" : "thermal") + " images are " +
                    std::to_string(common->first.first) + "x" +
                    std::to_string(common->first.second) +
                    ": another camera's image or a wrong file (not searched)";
    }
  }
  std::vector<BoardObservation> observations(jobs.size());
  std::atomic<size_t> next{0};
  std::mutex mutex;
  DetectionProgress progress;
  progress.total = static_cast<int>(jobs.size());
  const int log_every = std::max(1, options.log_every);
  const auto worker = [&]() {
    for (size_t i = next++; i < jobs.size(); i = next++) {
      const Job& job = jobs[i];
      BoardObservation obs;
      try {
        if (!odd_size[i].empty()) {
          obs.stem = job.file.stem().string();
          obs.image_path = job.file.string();
          obs.camera = job.camera;
          obs.reason = odd_size[i];
        } else {
          obs =
              DetectCheckerboardInFile(job.file, set.board, job.camera, options.camera[job.camera]);
        }
      } catch (const std::exception& e) {  // not expected: detection does not throw
        obs.stem = job.file.stem().string();
        obs.image_path = job.file.string();
        obs.camera = job.camera;
        obs.reason = std::string("detection error: ") + e.what();
      }
      std::lock_guard<std::mutex> lock(mutex);
      observations[i] = std::move(obs);
      ++progress.done;
      ++progress.images[job.camera];
      progress.found[job.camera] += observations[i].found;
      progress.last = &observations[i];
      if (options.progress) {
        options.progress(progress);
      } else if (progress.done % log_every == 0 || progress.done == progress.total) {
        LOG(INFO) << "detection: " << progress.done << "/" << progress.total
                  << " images (board found in " << progress.found[0] << " of " << progress.images[0]
                  << " visible, " << progress.found[1] << " of " << progress.images[1]
                  << " thermal)";
      }
    }
  };
  int num_threads = options.num_threads > 0 ? options.num_threads
                                            : static_cast<int>(std::thread::hardware_concurrency());
  num_threads = std::clamp(num_threads, 1, std::max(1, static_cast<int>(jobs.size())));
  std::vector<std::thread> threads;
  for (int t = 1; t < num_threads; ++t) threads.emplace_back(worker);
  worker();
  for (std::thread& t : threads) t.join();
  return observations;
}

// ---------------------------------------------------------------------------------------------
// Coverage and summaries

BoardCoverage MeasureCoverage(const BoardObservation& obs) {
  return MeasureCoverage(obs.corners, obs.image_width, obs.image_height);
}

BoardCoverage MeasureCoverage(const std::vector<Eigen::Vector2d>& corners, int image_width,
                              int image_height) {
  BoardCoverage coverage;
  if (corners.size() < 3 || image_width <= 0 || image_height <= 0) return coverage;
  std::vector<cv::Point2f> points;
  double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
  for (const Eigen::Vector2d& c : corners) {
    if (!c.allFinite()) continue;
    points.emplace_back(static_cast<float>(c.x()), static_cast<float>(c.y()));
    x0 = std::min(x0, c.x());
    x1 = std::max(x1, c.x());
    y0 = std::min(y0, c.y());
    y1 = std::max(y1, c.y());
  }
  if (points.size() < 3) return coverage;
  coverage.span_x = std::clamp((x1 - x0) / image_width, 0.0, 1.0);
  coverage.span_y = std::clamp((y1 - y0) / image_height, 0.0, 1.0);
  std::vector<cv::Point2f> hull;
  cv::convexHull(points, hull);
  coverage.hull_area_fraction = std::clamp(
      cv::contourArea(hull) / (static_cast<double>(image_width) * image_height), 0.0, 1.0);
  coverage.coverage = std::max(coverage.span_x, coverage.span_y);
  return coverage;
}

std::string CoverageRejection(const BoardObservation& obs, double min_coverage) {
  if (!obs.found || min_coverage <= 0.0) return "";
  const double coverage = MeasureCoverage(obs).coverage;
  if (coverage >= min_coverage) return "";
  std::ostringstream why;
  // Whole percents, unless rounding would print the limit itself ("40% (< 40%)").
  why << "board covers ";
  if (std::lround(100.0 * coverage) >= std::lround(100.0 * min_coverage))
    why << std::fixed << std::setprecision(1) << std::floor(1000.0 * coverage) / 10.0;
  else
    why << std::lround(100.0 * coverage);
  why << "% of the frame (< ";
  const double min_percent = 100.0 * min_coverage;
  if (std::abs(min_percent - std::round(min_percent)) < 1e-9)
    why << std::lround(min_percent);
  else
    why << std::fixed << std::setprecision(1) << min_percent;
  why << "%)";
  return why.str();
}

namespace {

// A reason without its per-image details, for counting: parenthesised parts and what follows a
// colon dropped ("no complete 8x7 board: only a 6x3 part ..." -> "no complete 8x7 board").
std::string ReasonKind(const std::string& reason) {
  std::string kind;
  int depth = 0;
  for (char ch : reason) {
    if (ch == '(') ++depth;
    if (depth == 0 && ch == ':') break;
    if (depth == 0) kind += ch;
    if (ch == ')' && depth > 0) --depth;
  }
  // Collapse the doubled spaces a removed " (...)" leaves and trim the end.
  std::string out;
  for (char ch : kind) {
    if (ch == ' ' && !out.empty() && out.back() == ' ') continue;
    out += ch;
  }
  while (!out.empty() && out.back() == ' ') out.pop_back();
  return out;
}

}  // namespace

std::string SummarizeDetections(const std::vector<BoardObservation>& observations) {
  std::ostringstream out;
  bool first_camera = true;
  for (int camera = 0; camera < 2; ++camera) {
    int images = 0, found = 0;
    std::map<std::string, int> reasons;
    for (const BoardObservation& obs : observations) {
      if (obs.camera != camera) continue;
      ++images;
      found += obs.found;
      if (!obs.found) {
        const std::string kind = ReasonKind(obs.reason);
        ++reasons[kind.empty() ? "unknown" : kind];
      }
    }
    if (images == 0) continue;
    if (!first_camera) out << "; ";
    first_camera = false;
    out << CameraFolder(camera) << ": " << found << " of " << images << " boards found";
    for (const auto& [reason, count] : reasons) out << ", " << count << " " << reason;
  }
  return out.str();
}

}  // namespace dualspec::calib
