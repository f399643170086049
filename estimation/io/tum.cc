#include "estimation/io/tum.h"

#include "estimation/io/csv.h"
#include "estimation/io/csv_geometry.h"

namespace dualspec::io {
namespace {

constexpr char kTumHeader[] = "# timestamp tx ty tz qx qy qz qw";

}  // namespace

std::vector<StampedPose> ReadTum(const std::filesystem::path& file) {
  CsvReader reader(file, {"timestamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw"},
                   "'timestamp tx ty tz qx qy qz qw' (seconds, metres, quaternion x,y,z,w)",
                   CsvSeparator::kWhitespace);
  std::vector<StampedPose> poses;
  IncreasingTimestamps order(/*seconds_in_file=*/true);
  while (reader.Next()) {
    const CsvRow& row = reader.row();
    StampedPose pose;
    pose.t_ns = row.SecondsAsNanoseconds(0);
    order.Check(row, pose.t_ns);
    const Eigen::Vector3d p = ReadVector3(row, 1);
    RefuseBeyond(row, 1, p, kMaxPosition, "m", "any relative navigation", "|p|");
    pose.pose = SE3d(ReadQuaternionXyzw(row, 4), p);
    poses.push_back(pose);
  }
  return poses;
}

void WriteTum(const std::filesystem::path& file, const std::vector<StampedPose>& poses) {
  CsvWriter writer(file, kTumHeader, ' ');
  for (const StampedPose& pose : poses) {
    writer.Timestamp(pose.t_ns, CsvWriter::TimeFormat::kSeconds);
    WriteVector3(writer, pose.pose.translation());
    WriteQuaternionXyzw(writer, pose.pose.rotation());
    writer.EndRow();
  }
  writer.Commit();
}

}  // namespace dualspec::io
