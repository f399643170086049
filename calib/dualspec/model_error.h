// Model error of an estimated camera against the true one, as the acceptance figures define it:
// the RMS over the image region the boards covered of |project_est(unproject_true(u)) - u|, i.e.
// the pixel at which the estimated model sees the ray the true model assigns to u.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "estimation/models/camera/camera_intrinsics.h"

namespace dualspec::calib {

/// Pixel centres on a grid of `step_px` that lie inside the convex hull of at least one board
/// (each board: its detected corners, NaN entries ignored).
std::vector<Eigen::Vector2d> CoveredPixels(const std::vector<std::vector<Eigen::Vector2d>>& boards,
                                           int width, int height, double step_px = 2.0);

struct ModelError {
  double rms_px = 0.0;
  double max_px = 0.0;
  int num_pixels = 0;  ///< pixels evaluated
  int num_failed = 0;  ///< pixels one of the models could not map (not in the RMS)
};

/// |project_est(unproject_true(u)) - u| over `pixels`.
ModelError ComputeModelError(const CameraIntrinsics& truth, const CameraIntrinsics& estimate,
                             const std::vector<Eigen::Vector2d>& pixels);

/// The model error the intrinsics covariance predicts: sqrt of the mean over `pixels` of
/// trace(J C J^T), J the Jacobian of the estimated projection of the pixel's ray by the
/// parameters (camchain layout, as CameraResult::covariance). An honest covariance makes
/// ComputeModelError come out near this.
double PredictedModelErrorRms(const CameraIntrinsics& estimate, const Eigen::MatrixXd& covariance,
                              const std::vector<Eigen::Vector2d>& pixels);

}  // namespace dualspec::calib
