// The one definition of pi and of the degree/radian factors (user-facing figures are in degrees,
// every computation in radians).
#pragma once

namespace dualspec {

inline constexpr double kPi = 3.14159265358979323846;
/// Degrees times this is radians.
inline constexpr double kDegToRad = kPi / 180.0;
/// Radians times this is degrees.
inline constexpr double kRadToDeg = 180.0 / kPi;

}  // namespace dualspec
