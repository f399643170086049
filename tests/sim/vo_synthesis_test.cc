// VO synthesis: the noise against the configured sigma model, dropout and outlier rates, the
// frame schedule, availability windows, the contrast fade, determinism and Validate().
#include "estimation/sim/vo_synthesis.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "estimation/models/geometry/so3.h"
#include "estimation/sim/rendezvous_trajectory.h"

namespace dualspec {
namespace {

constexpr int64_t kT0 = 1700000000LL * 1000000000LL;

RendezvousTrajectory Approach() {
  RendezvousTrajectoryParams params = RendezvousTrajectoryParams::TronApproach();
  params.t0_ns = kT0;
  return RendezvousTrajectory(params);
}

SE3d VisibleCamera() {
  Eigen::Matrix3d R_I_C;
  R_I_C << 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0;
  return SE3d(R_I_C, Eigen::Vector3d(0.05, 0.03, 0.0));
}

// A stream with noise only, fast enough for statistics.
VoStreamConfig NoisyStream(double rate_hz) {
  VoStreamConfig config;
  config.camera = 1;
  config.T_I_C = VisibleCamera();
  config.rate_hz = rate_hz;
  config.start_offset_s = 0.123;
  config.end_s = 110.0;
  config.sigma_position_base = 0.005;
  config.sigma_position_per_metre = 0.01;
  config.sigma_rotation = 0.004;
  return config;
}

// Bounds of a binomial proportion: 4.5 standard deviations around p (a false alarm about once
// in 10^5 runs).
void ExpectProportion(size_t hits, size_t trials, double p, const char* what) {
  ASSERT_GT(trials, 0u);
  const double observed = static_cast<double>(hits) / static_cast<double>(trials);
  const double sd = std::sqrt(p * (1.0 - p) / static_cast<double>(trials));
  EXPECT_NEAR(observed, p, 4.5 * sd) << what << ": " << hits << " of " << trials;
}

TEST(VoSynthesisTest, NoiseFollowsTheSigmaModel) {
  const RendezvousTrajectory trajectory = Approach();
  const VoStreamConfig config = NoisyStream(50.0);
  std::mt19937_64 rng(7);
  const VoStream stream = SynthesizeVo(trajectory, config, &rng);
  ASSERT_EQ(stream.measurements.size(), stream.frames.size());  // nothing dropped
  // Normalised errors, with the truth and the sigma model recomputed here, split by range so
  // that a sigma ignoring the range (or the wrong per-metre term) shows.
  double sum_sq_p[2] = {0, 0}, sum_sq_r[2] = {0, 0}, sum_p = 0;
  size_t count[2] = {0, 0};
  for (size_t i = 0; i < stream.measurements.size(); ++i) {
    const io::VoMeasurement& m = stream.measurements[i];
    EXPECT_EQ(m.camera, 1);
    const TrajectoryState s = trajectory.EvaluateNs(m.t_ns);
    const SE3d T_T_C = SE3d(s.R_T_I, s.p_T_I) * config.T_I_C;
    const double range = T_T_C.translation().norm();
    const double sigma_p = config.sigma_position_base + config.sigma_position_per_metre * range;
    EXPECT_NEAR(stream.TruthOf(i).sigma_position, sigma_p, 1e-15);
    EXPECT_NEAR(stream.TruthOf(i).range_m, range, 1e-12);
    const Eigen::Vector3d e_p = (m.T_T_C.translation() - T_T_C.translation()) / sigma_p;
    // R_meas = R_true Exp(n): the noise is the right difference.
    const Eigen::Vector3d e_r =
        LogQuaternion<double>(T_T_C.rotation().conjugate() * m.T_T_C.rotation()) /
        config.sigma_rotation;
    const int group = range < 1.2 ? 0 : 1;
    sum_sq_p[group] += e_p.squaredNorm();
    sum_sq_r[group] += e_r.squaredNorm();
    sum_p += e_p.sum();
    ++count[group];
  }
  std::printf(
      "frames near/far: %zu/%zu; normalised variance position %.3f/%.3f, rotation "
      "%.3f/%.3f\n",
      count[0], count[1], sum_sq_p[0] / (3.0 * count[0]), sum_sq_p[1] / (3.0 * count[1]),
      sum_sq_r[0] / (3.0 * count[0]), sum_sq_r[1] / (3.0 * count[1]));
  for (int g = 0; g < 2; ++g) {
    ASSERT_GT(count[g], 500u);
    // Mean of 3n squared standard normals: 1 +- sqrt(2 / (3n)); 5 sd.
    const double tolerance = 5.0 * std::sqrt(2.0 / (3.0 * count[g]));
    EXPECT_NEAR(sum_sq_p[g] / (3.0 * count[g]), 1.0, tolerance) << "group " << g;
    EXPECT_NEAR(sum_sq_r[g] / (3.0 * count[g]), 1.0, tolerance) << "group " << g;
  }
  const double n = static_cast<double>(count[0] + count[1]);
  EXPECT_NEAR(sum_p / (3.0 * n), 0.0, 5.0 / std::sqrt(3.0 * n));  // unbiased
}

TEST(VoSynthesisTest, DropoutAndOutlierRates) {
  const RendezvousTrajectory trajectory = Approach();
  VoStreamConfig config = NoisyStream(40.0);
  config.dropout_probability = 0.2;
  config.outlier_probability = 0.1;
  config.outlier_position_m = 0.3;
  config.outlier_rotation_rad = 0.2;
  std::mt19937_64 rng(11);
  const VoStream stream = SynthesizeVo(trajectory, config, &rng);
  const size_t frames = stream.frames.size();
  const size_t delivered = stream.measurements.size();
  ExpectProportion(stream.Count(VoFrameStatus::kDropped), frames, 0.2, "dropouts");
  ExpectProportion(stream.OutlierCount(), delivered, 0.1, "outliers");
  EXPECT_EQ(stream.Count(VoFrameStatus::kDelivered), delivered);
  // The flags tell the truth: outliers jump by 0.3 to 0.6 m and 0.2 to 0.4 rad on top of the
  // noise, inliers stay within 6 sigma.
  const std::vector<bool> flags = stream.OutlierFlags();
  ASSERT_EQ(flags.size(), delivered);
  for (size_t i = 0; i < delivered; ++i) {
    const VoFrameTruth& truth = stream.TruthOf(i);
    const io::VoMeasurement& m = stream.measurements[i];
    const double e_p = (m.T_T_C.translation() - truth.T_T_C.translation()).norm();
    const double e_r =
        LogQuaternion<double>(truth.T_T_C.rotation().conjugate() * m.T_T_C.rotation()).norm();
    EXPECT_EQ(flags[i], truth.outlier);
    if (flags[i]) {
      EXPECT_GT(e_p, 0.3 - 6.0 * truth.sigma_position) << i;
      EXPECT_LT(e_p, 0.6 + 6.0 * truth.sigma_position) << i;
      EXPECT_GT(e_r, 0.2 - 6.0 * truth.sigma_rotation) << i;
    } else {
      EXPECT_LT(e_p, 6.0 * truth.sigma_position) << i;
      EXPECT_LT(e_r, 6.0 * truth.sigma_rotation) << i;
    }
  }
}

TEST(VoSynthesisTest, ScheduleIsSortedAndUnsynchronised) {
  const RendezvousTrajectory trajectory = Approach();
  VoStreamConfig a = NoisyStream(1.0);
  a.camera = 0;
  a.start_offset_s = 0.25;
  a.dropout_probability = 0.3;
  VoStreamConfig b = a;
  b.camera = 1;
  b.start_offset_s = 0.61;
  std::mt19937_64 rng_a(1), rng_b(2);
  const VoStream stream_a = SynthesizeVo(trajectory, a, &rng_a);
  const VoStream stream_b = SynthesizeVo(trajectory, b, &rng_b);
  // Frames at offset + k / rate up to end_s: 0.25, 1.25, ..., 109.25 s -> 110 frames.
  ASSERT_EQ(stream_a.frames.size(), 110u);
  for (size_t k = 0; k < stream_a.frames.size(); ++k)
    EXPECT_EQ(stream_a.frames[k].t_ns, kT0 + 250000000LL + static_cast<int64_t>(k) * 1000000000LL);
  for (const VoStream* s : {&stream_a, &stream_b}) {
    for (size_t i = 1; i < s->measurements.size(); ++i)
      EXPECT_GT(s->measurements[i].t_ns, s->measurements[i - 1].t_ns);
    EXPECT_LT(s->measurements.size(), s->frames.size());  // some were dropped
  }
  for (const io::VoMeasurement& m : stream_a.measurements) {
    EXPECT_EQ(m.camera, 0);
    for (const io::VoMeasurement& n : stream_b.measurements) EXPECT_NE(m.t_ns, n.t_ns);
  }
}

TEST(VoSynthesisTest, AvailabilityWindowsRespected) {
  const RendezvousTrajectory trajectory = Approach();
  VoStreamConfig config = NoisyStream(5.0);
  config.unavailable = {{10.0, 25.0}, {60.0, 61.0}, {100.0, 1e9}};
  std::mt19937_64 rng(3);
  const VoStream stream = SynthesizeVo(trajectory, config, &rng);
  size_t inside = 0;
  for (const VoFrameTruth& frame : stream.frames) {
    const double t = 1e-9 * static_cast<double>(frame.t_ns - kT0);
    const bool off = (t >= 10.0 && t < 25.0) || (t >= 60.0 && t < 61.0) || t >= 100.0;
    // No dropouts configured: every frame outside a window is delivered.
    EXPECT_EQ(frame.status == VoFrameStatus::kUnavailable, off) << "t=" << t;
    EXPECT_EQ(frame.status == VoFrameStatus::kDelivered, !off) << "t=" << t;
    inside += off ? 1 : 0;
  }
  for (const io::VoMeasurement& m : stream.measurements) {
    const double t = 1e-9 * static_cast<double>(m.t_ns - kT0);
    EXPECT_FALSE((t >= 10.0 && t < 25.0) || (t >= 60.0 && t < 61.0) || t >= 100.0) << t;
  }
  // 15 s + 1 s + 10 s at 5 Hz (the offset 0.123 s keeps frames off the window edges).
  EXPECT_EQ(inside, 130u);
  EXPECT_EQ(stream.Count(VoFrameStatus::kUnavailable), 130u);
  EXPECT_EQ(stream.measurements.size(), stream.frames.size() - 130u);
}

TEST(VoSynthesisTest, FadeRaisesNoiseAndDropouts) {
  const RendezvousTrajectory trajectory = Approach();
  VoStreamConfig config = NoisyStream(20.0);
  config.dropout_probability = 0.05;
  config.fade.start_s = 40.0;
  config.fade.end_s = 80.0;
  config.fade.noise_scale_at_end = 4.0;
  config.fade.dropout_probability_at_end = 0.7;
  EXPECT_EQ(config.fade.Weight(30.0), 0.0);
  EXPECT_DOUBLE_EQ(config.fade.Weight(50.0), 0.25);
  EXPECT_EQ(config.fade.Weight(90.0), 1.0);
  std::mt19937_64 rng(5);
  const VoStream stream = SynthesizeVo(trajectory, config, &rng);
  size_t early = 0, early_dropped = 0, late = 0, late_dropped = 0;
  for (const VoFrameTruth& frame : stream.frames) {
    const double t = 1e-9 * static_cast<double>(frame.t_ns - kT0);
    const double scale = 1.0 + 3.0 * config.fade.Weight(t);
    EXPECT_NEAR(frame.sigma_position, scale * (0.005 + 0.01 * frame.range_m), 1e-15);
    EXPECT_NEAR(frame.sigma_rotation, scale * 0.004, 1e-15);
    const bool dropped = frame.status == VoFrameStatus::kDropped;
    if (t < 40.0) {
      ++early;
      early_dropped += dropped ? 1 : 0;
    } else if (t >= 80.0) {
      ++late;
      late_dropped += dropped ? 1 : 0;
    }
  }
  ExpectProportion(early_dropped, early, 0.05, "before the fade");
  ExpectProportion(late_dropped, late, 0.7, "after the fade");
}

TEST(VoSynthesisTest, DeterministicPerSeed) {
  const RendezvousTrajectory trajectory = Approach();
  VoStreamConfig config = NoisyStream(2.0);
  config.dropout_probability = 0.2;
  config.outlier_probability = 0.1;
  std::mt19937_64 rng1(42), rng2(42), rng3(43);
  const VoStream a = SynthesizeVo(trajectory, config, &rng1);
  const VoStream b = SynthesizeVo(trajectory, config, &rng2);
  const VoStream c = SynthesizeVo(trajectory, config, &rng3);
  ASSERT_EQ(a.measurements.size(), b.measurements.size());
  for (size_t i = 0; i < a.measurements.size(); ++i) {
    EXPECT_EQ(a.measurements[i].t_ns, b.measurements[i].t_ns);
    EXPECT_EQ(a.measurements[i].T_T_C.Matrix(), b.measurements[i].T_T_C.Matrix());
  }
  EXPECT_EQ(a.OutlierFlags(), b.OutlierFlags());
  bool differs = a.measurements.size() != c.measurements.size();
  for (size_t i = 0; !differs && i < a.measurements.size(); ++i)
    differs = a.measurements[i].T_T_C.Matrix() != c.measurements[i].T_T_C.Matrix();
  EXPECT_TRUE(differs);
  // Frames draw the same numbers whatever happens to them: a window does not change the noise
  // of the frames outside it.
  VoStreamConfig windowed = config;
  windowed.unavailable = {{20.0, 30.0}};
  std::mt19937_64 rng4(42);
  const VoStream w = SynthesizeVo(trajectory, windowed, &rng4);
  size_t j = 0;
  for (size_t i = 0; i < a.measurements.size(); ++i) {
    const double t = 1e-9 * static_cast<double>(a.measurements[i].t_ns - kT0);
    if (t >= 20.0 && t < 30.0) continue;
    ASSERT_LT(j, w.measurements.size());
    EXPECT_EQ(w.measurements[j].t_ns, a.measurements[i].t_ns);
    EXPECT_EQ(w.measurements[j].T_T_C.Matrix(), a.measurements[i].T_T_C.Matrix());
    ++j;
  }
  EXPECT_EQ(j, w.measurements.size());
}

TEST(VoSynthesisTest, Validate) {
  EXPECT_EQ(NoisyStream(1.0).Validate(), "");
  VoStreamConfig c = NoisyStream(1.0);
  c.rate_hz = 0.0;
  EXPECT_NE(c.Validate().find("rate_hz"), std::string::npos);
  c = NoisyStream(1.0);
  c.dropout_probability = 1.5;
  EXPECT_NE(c.Validate().find("dropout_probability"), std::string::npos);
  c = NoisyStream(1.0);
  c.sigma_rotation = -1.0;
  EXPECT_NE(c.Validate().find("sigmas"), std::string::npos);
  c = NoisyStream(1.0);
  c.unavailable = {{5.0, 4.0}};
  EXPECT_NE(c.Validate().find("unavailable[0]"), std::string::npos);
  c = NoisyStream(1.0);
  c.camera = 2;
  EXPECT_NE(c.Validate().find("camera"), std::string::npos);
  c = NoisyStream(1.0);
  c.fade.start_s = 10.0;
  c.fade.end_s = 5.0;
  EXPECT_NE(c.Validate().find("fade"), std::string::npos);
}

}  // namespace
}  // namespace dualspec
