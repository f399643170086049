// Vectors and quaternions as consecutive CSV fields. The file orders (EuRoC w,x,y,z; TUM x,y,z,w)
// are converted only through so3.h's QuaternionFrom*/QuaternionTo* helpers.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>

#include "estimation/io/csv.h"

namespace dualspec::io {

/// Positions (VO, ground truth, TUM) per axis, m: any relative navigation, with room (1e5 km).
inline constexpr double kMaxPosition = 1e8;

Eigen::Vector3d ReadVector3(const CsvRow& row, size_t first_column);
/// Fails `row` at the first of v's 3 columns beyond `limit` in magnitude: "<column>: <value>
/// <unit> is beyond <beyond> (<symbol> <= <limit>)".
void RefuseBeyond(const CsvRow& row, size_t first_column, const Eigen::Vector3d& v, double limit,
                  const std::string& unit, const std::string& beyond, const std::string& symbol);
/// Unit quaternion from fields w,x,y,z (EuRoC); InputError when far from unit norm
/// (rotation_checks.h).
Eigen::Quaterniond ReadQuaternionWxyz(const CsvRow& row, size_t first_column);
/// Same from fields x,y,z,w (TUM).
Eigen::Quaterniond ReadQuaternionXyzw(const CsvRow& row, size_t first_column);

void WriteVector3(CsvWriter& writer, const Eigen::Vector3d& v);
void WriteQuaternionWxyz(CsvWriter& writer, const Eigen::Quaterniond& q);
void WriteQuaternionXyzw(CsvWriter& writer, const Eigen::Quaterniond& q);

}  // namespace dualspec::io
