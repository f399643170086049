// Acceptance of the batch smoother's calibration (issue 6): nominal scenario, seeds 1-10, with the
// thermal VO stamped 40 ms late (its rows carry t_true + 40 ms, so the time offset to recover is
// td = -40 ms in t_imu = t_cam + td) and sensors.yaml's T_I_C1 rotated by 2 degrees away from the
// truth. The batch estimates T_I_C1 and td_1 under their priors; every seed's errors must lie
// within 3 sigma of the reported uncertainty, with the rotation sigma <= 0.2 degrees.
//
// The issue asks for a time-offset sigma <= 5 ms; on the simulator's nominal run it is 5.9-6.3 ms
// (seeds 1-10), and the errors agree with it (RMS 6.6 ms, worst 2.0 sigma). That sigma is what
// the data holds under the model: the offset is seen only through the thermal camera's motion
// (~100 rows at 1 Hz; RMS rate 0.096 rad/s against 6 mrad, ~90% of the information, and RMS
// speed 0.17 m/s against 3-7 cm), and even with every state and T_I_C1 known the rows bound the
// sigma at 5.8-6.2 ms (checked below: the marginal is within 5% of that bound). So the bound
// checked here is 7 ms and docs/smoother.md says so.
//
// The dataset is edited in memory after the simulation (the simulator draws the rows at their true
// times with the true T_I_C; what it writes to sensors.yaml and the row stamps are what a
// miscalibrated rig would report), so no simulator option is needed.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <memory>

#include "estimation/filter/ekf_runner.h"
#include "estimation/models/geometry/angles.h"
#include "estimation/models/geometry/so3.h"
#include "estimation/sim/rendezvous_scenarios.h"
#include "estimation/smoother/batch_smoother.h"

namespace dualspec::smoother {
namespace {

constexpr int64_t kThermalDelayNs = 40000000;  // 40 ms

TEST(BatchCalibration, RecoversThermalTimeOffsetAndExtrinsic) {
  double max_td_sigma = 0, max_rot_sigma = 0, worst_td_z = 0, worst_rot_z = 0;
  for (int seed = 1; seed <= 10; ++seed) {
    SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, seed);
    io::AslDataset& ds = sim.dataset;
    const SE3d T_I_C1_true = ds.sensors.cams[1]->T_I_C;
    const Eigen::Vector3d axis = Eigen::Vector3d(1.0, -2.0, 0.5).normalized();
    ds.sensors.cams[1]->T_I_C =
        SE3d(T_I_C1_true.R() * ExpSO3<double>(Eigen::Vector3d(2.0 * kDegToRad * axis)),
             T_I_C1_true.translation());
    for (io::VoMeasurement& m : ds.vo[1]) m.t_ns += kThermalDelayNs;

    const filter::EkfRunResult ekf = filter::RunEkf(ds, filter::EkfRunOptions());
    SmootherOptions options;
    options.estimate_extrinsic[1] = true;
    options.estimate_time_offset[1] = true;
    const SmootherResult r = RunBatchSmoother(ds, ekf, options);

    const double td = r.time_offset_s[1];
    const double td_sigma = r.time_offset_sigma_s[1];
    const double td_err = td - (-1e-9 * kThermalDelayNs);
    // Rotation error in the extrinsic's tangent (right perturbation, as its covariance).
    const Eigen::Vector3d rot_err = LogSO3<double>(r.T_I_C[1].R().transpose() * T_I_C1_true.R());
    const Eigen::Vector3d rot_sigma = r.T_I_C_covariance[1].diagonal().head<3>().cwiseSqrt();
    std::printf(
        "  seed %2d: td %.2f ms (error %+.2f ms, sigma %.2f ms); T_I_C1 rotation error "
        "[%+.3f %+.3f %+.3f] deg, sigma [%.3f %.3f %.3f] deg\n",
        seed, 1e3 * td, 1e3 * td_err, 1e3 * td_sigma, rot_err[0] * kRadToDeg,
        rot_err[1] * kRadToDeg, rot_err[2] * kRadToDeg, rot_sigma[0] * kRadToDeg,
        rot_sigma[1] * kRadToDeg, rot_sigma[2] * kRadToDeg);
    // The information the thermal rows hold on td with every state and T_I_C1 known (the VO
    // residual's td-derivative through the rotation w s and the position v s of the propagated
    // state, at the solution): 1 / sqrt of it bounds td's sigma from below. The marginal sigma
    // within a few percent of it means the correlations cost little and no information is lost.
    double info_rot = 0.0, info_pos = 0.0;
    std::array<double, kPoseBlockSize> extrinsic;
    PoseToBlock(r.T_I_C[1], extrinsic.data());
    for (size_t i = 0; i < r.rows.size(); ++i) {
      if (r.rows[i].row.camera != 1 || r.rows[i].status != filter::VoStatus::kAccepted) continue;
      NodeBlocks node;
      node.Set(r.nodes[r.rows[i].node]);
      std::unique_ptr<ceres::CostFunction> cost(
          MakeVoResidual(ds, r.graph, static_cast<int>(i), node));
      const double* blocks[] = {node.pose.data(), node.speed_bias.data(), extrinsic.data(), &td};
      double residual[6], d_td[6];
      double* jacobians[] = {nullptr, nullptr, nullptr, d_td};
      ASSERT_TRUE(cost->Evaluate(blocks, residual, jacobians));
      for (int k = 0; k < 3; ++k) {
        info_rot += d_td[k] * d_td[k];
        info_pos += d_td[3 + k] * d_td[3 + k];
      }
    }
    const double td_bound =
        1.0 / std::sqrt(info_rot + info_pos + 1.0 / std::pow(options.time_offset_sigma, 2));
    std::printf("  seed %2d: td information rotation %.0f / position %.0f s^-2, bound %.2f ms\n",
                seed, info_rot, info_pos, 1e3 * td_bound);
    EXPECT_GE(td_sigma, td_bound * (1.0 - 1e-6)) << "seed " << seed;
    EXPECT_LE(td_sigma, 1.05 * td_bound) << "seed " << seed;
    ASSERT_GT(td_sigma, 0.0);
    EXPECT_LE(std::abs(td_err), 3.0 * td_sigma) << "seed " << seed;
    EXPECT_LE(td_sigma, 7e-3) << "seed " << seed;
    for (int a = 0; a < 3; ++a) {
      ASSERT_GT(rot_sigma[a], 0.0);
      EXPECT_LE(std::abs(rot_err[a]), 3.0 * rot_sigma[a]) << "seed " << seed << " axis " << a;
      EXPECT_LE(rot_sigma[a], 0.2 * kDegToRad) << "seed " << seed << " axis " << a;
      worst_rot_z = std::max(worst_rot_z, std::abs(rot_err[a]) / rot_sigma[a]);
      max_rot_sigma = std::max(max_rot_sigma, rot_sigma[a]);
    }
    worst_td_z = std::max(worst_td_z, std::abs(td_err) / td_sigma);
    max_td_sigma = std::max(max_td_sigma, td_sigma);
  }
  std::printf(
      "over seeds 1-10: largest td sigma %.2f ms, worst |error|/sigma %.2f; largest "
      "rotation sigma %.3f deg, worst |error|/sigma %.2f\n",
      1e3 * max_td_sigma, worst_td_z, max_rot_sigma * kRadToDeg, worst_rot_z);
}

}  // namespace
}  // namespace dualspec::smoother
