// Vectors and quaternions as CSV fields: exact round trips in both file orders, the order really
// is the one the name says, and rows that are no rotation are rejected with file, line, columns.
#include "estimation/io/csv_geometry.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "estimation/io/error.h"
#include "tests/io/io_test_util.h"
#include "tests/test_support.h"

namespace dualspec::io {
namespace {

namespace fs = std::filesystem;
using testing::ErrorMessage;
using testing::ReadText;
using testing::WriteText;

Eigen::Quaterniond RandomRotation(std::mt19937_64* rng) {
  std::normal_distribution<double> n;
  Eigen::Quaterniond q(n(*rng), n(*rng), n(*rng), n(*rng));
  q.normalize();
  return q;
}

TEST(CsvGeometryTest, RoundTripIsExactInBothOrders) {
  const fs::path dir = ::dualspec::testing::ScratchDir("csv_geometry_round_trip");
  std::mt19937_64 rng(3);
  std::vector<Eigen::Vector3d> vectors;
  std::vector<Eigen::Quaterniond> rotations;
  CsvWriter writer(dir / "t.csv", "#x,y,z,qw,qx,qy,qz,qx,qy,qz,qw");
  for (int i = 0; i < 200; ++i) {
    vectors.push_back(Eigen::Vector3d::Random() * std::pow(10.0, i % 7 - 3));
    rotations.push_back(RandomRotation(&rng));
    WriteVector3(writer, vectors.back());
    WriteQuaternionWxyz(writer, rotations.back());
    WriteQuaternionXyzw(writer, rotations.back());
    writer.EndRow();
  }
  writer.Commit();
  CsvReader reader(dir / "t.csv", std::vector<std::string>(11, "f"), "x,y,z,...");
  for (int i = 0; i < 200; ++i) {
    ASSERT_TRUE(reader.Next());
    EXPECT_EQ(ReadVector3(reader.row(), 0), vectors[i]);
    const Eigen::Quaterniond wxyz = ReadQuaternionWxyz(reader.row(), 3);
    const Eigen::Quaterniond xyzw = ReadQuaternionXyzw(reader.row(), 7);
    // Printed exactly and normalised again on reading: equal to round-off of one normalisation.
    EXPECT_LT((wxyz.coeffs() - rotations[i].coeffs()).norm(), 4e-16);
    EXPECT_LT((xyzw.coeffs() - rotations[i].coeffs()).norm(), 4e-16);
  }
  EXPECT_FALSE(reader.Next());
}

TEST(CsvGeometryTest, FieldOrderIsTheDocumentedOne) {
  const fs::path dir = ::dualspec::testing::ScratchDir("csv_geometry_order");
  // Distinct components (w, x, y, z) = (1, 2, 3, 4) / sqrt(30), so every position is visible.
  const Eigen::Quaterniond q = Eigen::Quaterniond(1.0, 2.0, 3.0, 4.0).normalized();
  CsvWriter writer(dir / "t.csv", "#qw,qx,qy,qz,qx,qy,qz,qw");
  WriteQuaternionWxyz(writer, q);
  WriteQuaternionXyzw(writer, q);
  writer.EndRow();
  writer.Commit();
  CsvReader reader(dir / "t.csv", std::vector<std::string>(8, "q"), "qw,...");
  ASSERT_TRUE(reader.Next());
  const CsvRow& row = reader.row();
  const double expected_wxyz[4] = {q.w(), q.x(), q.y(), q.z()};
  const double expected_xyzw[4] = {q.x(), q.y(), q.z(), q.w()};
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(row.Double(i), expected_wxyz[i]) << "EuRoC field " << i;
    EXPECT_EQ(row.Double(4 + i), expected_xyzw[i]) << "TUM field " << i;
  }
}

TEST(CsvGeometryTest, NonUnitQuaternionIsRejectedWithFileLineAndColumns) {
  const fs::path dir = ::dualspec::testing::ScratchDir("csv_geometry_bad");
  WriteText(dir / "ok.csv", "#qw,qx,qy,qz\n0.70710678,0,0,0.70710678\n");
  CsvReader ok(dir / "ok.csv", {"qw", "qx", "qy", "qz"}, "qw,qx,qy,qz");
  ASSERT_TRUE(ok.Next());
  // Eight printed digits are within the round-off tolerance: normalised silently.
  EXPECT_NEAR(ReadQuaternionWxyz(ok.row(), 0).norm(), 1.0, 1e-15);

  WriteText(dir / "bad.csv", "#qw,qx,qy,qz\n# a comment\n0.5,0.5,0.5,0.2\n");
  CsvReader bad(dir / "bad.csv", {"qw", "qx", "qy", "qz"}, "qw,qx,qy,qz");
  ASSERT_TRUE(bad.Next());
  const std::string message = ErrorMessage([&] { ReadQuaternionWxyz(bad.row(), 0); });
  EXPECT_CONTAINS(message, "bad.csv:3");
  EXPECT_CONTAINS(message, "qw");
  EXPECT_CONTAINS(message, "qz");
  EXPECT_CONTAINS(message, "not 1");
  EXPECT_CONTAINS(message, "w,x,y,z");
}

}  // namespace
}  // namespace dualspec::io
