#include "estimation/io/rotation_checks.h"

#include <cmath>

#include "estimation/io/numbers.h"
#include "estimation/models/geometry/so3.h"

namespace dualspec::io {

bool NormalizeFileQuaternion(const Eigen::Quaterniond& q, Eigen::Quaterniond* unit,
                             std::string* problem) {
  const double norm = q.norm();
  if (!(std::abs(norm - 1.0) <= kUnitQuaternionTolerance)) {
    *problem = "quaternion norm is " + FormatDouble(norm) + ", not 1 (tolerance " +
               FormatDouble(kUnitQuaternionTolerance) + ")";
    return false;
  }
  *unit = q.normalized();
  return true;
}

RotationCheck CheckFileRotation(const Eigen::Matrix3d& R, Eigen::Matrix3d* rotation,
                                double* deviation, std::string* problem) {
  *deviation = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  const double det = R.determinant();
  if (!(det > 0.0) || !(*deviation <= kOrthonormalProjectTolerance)) {
    *problem =
        det > 0.0
            ? "rotation block is not orthonormal (max |R^T R - I| = " + FormatDouble(*deviation) +
                  ", tolerance " + FormatDouble(kOrthonormalProjectTolerance) + ")"
            : "rotation block has determinant " + FormatDouble(det) +
                  " (a reflection or a degenerate matrix), not +1";
    return RotationCheck::kRejected;
  }
  *rotation = ProjectToSO3(R);
  if (*deviation <= kOrthonormalTolerance) return RotationCheck::kOk;
  *problem = "rotation block is only approximately orthonormal (max |R^T R - I| = " +
             FormatDouble(*deviation) + "); projected onto the nearest rotation";
  return RotationCheck::kProjected;
}

}  // namespace dualspec::io
