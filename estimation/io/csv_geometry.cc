#include "estimation/io/csv_geometry.h"

#include <cmath>
#include <string>

#include "estimation/io/numbers.h"
#include "estimation/io/rotation_checks.h"
#include "estimation/models/geometry/so3.h"

namespace dualspec::io {
namespace {

Eigen::Quaterniond CheckedUnit(const CsvRow& row, size_t first_column, const Eigen::Quaterniond& q,
                               const char* order) {
  Eigen::Quaterniond unit;
  std::string problem;
  if (!NormalizeFileQuaternion(q, &unit, &problem)) {
    row.Fail(row.DescribeColumn(first_column) + " to " + row.DescribeColumn(first_column + 3) +
                 ": " + problem,
             std::string("write a unit quaternion in the order ") + order +
                 " (check that the columns are not swapped)");
  }
  return unit;
}

void WriteVector4(CsvWriter& writer, const Eigen::Vector4d& v) {
  for (int i = 0; i < 4; ++i) writer.Double(v[i]);
}

}  // namespace

Eigen::Vector3d ReadVector3(const CsvRow& row, size_t first_column) {
  return Eigen::Vector3d(row.Double(first_column), row.Double(first_column + 1),
                         row.Double(first_column + 2));
}

Eigen::Quaterniond ReadQuaternionWxyz(const CsvRow& row, size_t first_column) {
  const size_t c = first_column;
  return CheckedUnit(
      row, c,
      QuaternionFromWxyz(row.Double(c), row.Double(c + 1), row.Double(c + 2), row.Double(c + 3)),
      "w,x,y,z");
}

Eigen::Quaterniond ReadQuaternionXyzw(const CsvRow& row, size_t first_column) {
  const size_t c = first_column;
  return CheckedUnit(
      row, c,
      QuaternionFromXyzw(row.Double(c), row.Double(c + 1), row.Double(c + 2), row.Double(c + 3)),
      "x,y,z,w");
}

void WriteVector3(CsvWriter& writer, const Eigen::Vector3d& v) {
  writer.Double(v.x()).Double(v.y()).Double(v.z());
}

void WriteQuaternionWxyz(CsvWriter& writer, const Eigen::Quaterniond& q) {
  WriteVector4(writer, QuaternionToWxyz(q));
}

void WriteQuaternionXyzw(CsvWriter& writer, const Eigen::Quaterniond& q) {
  WriteVector4(writer, QuaternionToXyzw(q));
}

void RefuseBeyond(const CsvRow& row, size_t first_column, const Eigen::Vector3d& v, double limit,
                  const std::string& unit, const std::string& beyond, const std::string& symbol) {
  for (int k = 0; k < 3; ++k) {
    if (std::abs(v[k]) <= limit) continue;
    row.Fail(row.DescribeColumn(first_column + k) + ": " + FormatDouble(v[k]) + " " + unit +
                 " is beyond " + beyond + " (" + symbol + " <= " + FormatDouble(limit) + ")",
             "remove or fix the row");
  }
}

}  // namespace dualspec::io
