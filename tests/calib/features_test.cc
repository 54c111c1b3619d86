// Scene features (features.h) on the simulated head's surroundings: found
// spread over each view, matched between views guided by the head's
// rotation, at positions that agree with the true geometry to a fraction of
// a pixel, and joined into tracks across a grid of views.
#include "pthead/calib/features.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <opencv2/imgproc.hpp>

#include "pthead/calib/rigid.h"
#include "pthead/sim/surroundings.h"

namespace pthead::calib {
namespace {

const ImageSize kSize{640, 480};
const Intrinsics kTrue{700, 700, 320, 240, 0, {}};
const Rigid kCameraFromRobot{Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0.05, -0.03)};

Rigid CameraFromBase(double pan_deg, double tilt_deg) {
  return kCameraFromRobot * BaseFromRobot(DegToRad(pan_deg), DegToRad(tilt_deg)).Inverse();
}

struct Grid {
  std::vector<Rigid> camera_from_base;
  std::vector<ViewFeatures> features;
};

// A 3 x 3 grid of views 6 degrees apart of `scene`, and their features.
Grid Views(const sim::Surroundings& scene) {
  Grid g;
  sim::RenderOptions o;
  o.supersampling = 2;
  o.noise_sigma = 0.01;
  for (int t = -1; t <= 1; ++t) {
    for (int p = -1; p <= 1; ++p) {
      g.camera_from_base.push_back(CameraFromBase(6.0 * p, 6.0 * t));
      cv::Mat reflectance;
      EXPECT_TRUE(sim::RenderSurroundings(scene, kTrue, kSize, g.camera_from_base.back(), 0, o,
                                          &reflectance)
                      .ok());
      o.seed += 1;
      auto image = sim::Expose(reflectance, o);
      EXPECT_TRUE(image.ok());
      auto f = DetectFeatures(*image, FeatureOptions{});
      EXPECT_TRUE(f.ok());
      g.features.push_back(std::move(*f));
    }
  }
  return g;
}

TEST(Features, MatchedAcrossTheHeadsTurnsAtTheTruePositionsAndJoinedIntoTracks) {
  const sim::Surroundings scene = sim::NearSurroundings(5);
  const Grid g = Views(scene);
  for (const ViewFeatures& f : g.features) {
    EXPECT_GT(f.points.size(), 500u);
    EXPECT_EQ(f.descriptors.rows, static_cast<int>(f.points.size()));
  }
  // The guide: the rotation the head made, through intrinsics 2% off.
  Intrinsics nominal = kTrue;
  nominal.ku *= 1.02;
  nominal.kv *= 1.02;
  std::vector<std::pair<int, int>> pairs;
  std::vector<std::vector<FeatureMatch>> matches;
  std::vector<double> errors;
  for (int a = 0; a < 9; ++a) {
    for (int b = a + 1; b < 9; ++b) {
      const Rigid b_from_a = g.camera_from_base[static_cast<size_t>(b)] *
                             g.camera_from_base[static_cast<size_t>(a)].Inverse();
      auto guide = [&](const Eigen::Vector2d& q) { return RotatedPixel(nominal, b_from_a.R, q); };
      pairs.emplace_back(a, b);
      matches.push_back(MatchFeatures(g.features[static_cast<size_t>(a)],
                                      g.features[static_cast<size_t>(b)], guide, FeatureOptions{}));
      // Each match against the truth: view a's ray to the surface it meets,
      // imaged in view b.
      for (const FeatureMatch& m : matches.back()) {
        const auto point =
            sim::SeenPoint(scene, kTrue, g.camera_from_base[static_cast<size_t>(a)],
                           g.features[static_cast<size_t>(a)].points[static_cast<size_t>(m.a)]);
        if (!point) continue;
        const Eigen::Vector2d expected =
            Project(kTrue, g.camera_from_base[static_cast<size_t>(b)] * *point);
        errors.push_back(
            (g.features[static_cast<size_t>(b)].points[static_cast<size_t>(m.b)] - expected)
                .norm());
      }
    }
  }
  ASSERT_GT(errors.size(), 2000u);
  std::sort(errors.begin(), errors.end());
  const double median = errors[errors.size() / 2];
  const double p95 = errors[errors.size() * 95 / 100];
  const auto wrong = std::count_if(errors.begin(), errors.end(), [](double e) { return e > 3; });
  double ss = 0;
  size_t n = 0;
  for (double e : errors) {
    if (e > 3) continue;
    ss += e * e;
    ++n;
  }
  std::cout << errors.size() << " matches: position error median " << median << " px, 95% " << p95
            << " px, RMS of those within 3 px " << std::sqrt(ss / static_cast<double>(n)) << " px; "
            << wrong << " more than 3 px off" << std::endl;
  EXPECT_LT(median, 0.3);
  EXPECT_LT(static_cast<double>(wrong), 0.02 * static_cast<double>(errors.size()));
  // Tracks: features seen in three views and more.
  const std::vector<Track> tracks = JoinTracks(g.features, pairs, matches);
  const auto long_tracks = std::count_if(tracks.begin(), tracks.end(),
                                         [](const Track& t) { return t.seen.size() >= 3; });
  std::cout << tracks.size() << " tracks, " << long_tracks << " of 3 views or more" << std::endl;
  EXPECT_GT(long_tracks, 300);
  for (const Track& t : tracks) {
    for (size_t k = 1; k < t.seen.size(); ++k) ASSERT_LT(t.seen[k - 1].view, t.seen[k].view);
  }
}

// The RMS of each observation's error against the truth (its anchor's ray
// traced to the surface it meets, imaged in its view), of those within
// 3 px (the rest are wrong matches, for the robust loss).
struct TrackErrors {
  double rms_px = 0;
  size_t observations = 0;
};
TrackErrors ErrorsOf(const std::vector<Track>& tracks, const Grid& g,
                     const sim::Surroundings& scene) {
  double ss = 0;
  TrackErrors out;
  for (const Track& t : tracks) {
    const auto point = sim::SeenPoint(
        scene, kTrue, g.camera_from_base[static_cast<size_t>(t.seen[0].view)], t.seen[0].pixel);
    if (!point) continue;
    for (size_t k = 1; k < t.seen.size(); ++k) {
      const Eigen::Vector2d expected =
          Project(kTrue, g.camera_from_base[static_cast<size_t>(t.seen[k].view)] * *point);
      const Eigen::Vector2d e = t.seen[k].pixel - expected;
      if (e.norm() > 3) continue;
      ss += e.squaredNorm();
      ++out.observations;
    }
  }
  out.rms_px = std::sqrt(ss / static_cast<double>(std::max<size_t>(1, out.observations)));
  return out;
}

TEST(Features, RefinedTracksAgreeWithTheTruthBetterThanSiftsPositions) {
  const sim::Surroundings scene = sim::FarSurroundings(3);
  const Grid g = Views(scene);
  std::vector<std::pair<int, int>> pairs;
  std::vector<std::vector<FeatureMatch>> matches;
  Intrinsics nominal = kTrue;
  nominal.ku *= 1.02;
  nominal.kv *= 1.02;
  auto guide = [&](int a, int b, const Eigen::Vector2d& q) {
    const Rigid b_from_a = g.camera_from_base[static_cast<size_t>(b)] *
                           g.camera_from_base[static_cast<size_t>(a)].Inverse();
    return RotatedPixel(nominal, b_from_a.R, q);
  };
  for (int a = 0; a < 9; ++a) {
    for (int b = a + 1; b < 9; ++b) {
      pairs.emplace_back(a, b);
      matches.push_back(MatchFeatures(
          g.features[static_cast<size_t>(a)], g.features[static_cast<size_t>(b)],
          [&](const Eigen::Vector2d& q) { return guide(a, b, q); }, FeatureOptions{}));
    }
  }
  const std::vector<Track> sift = JoinTracks(g.features, pairs, matches);
  const std::vector<Track> refined = RefineTracks(g.features, sift, guide, FeatureOptions{});
  const TrackErrors before = ErrorsOf(sift, g, scene), after = ErrorsOf(refined, g, scene);
  std::cout << "SIFT: " << before.observations << " observations, RMS error " << before.rms_px
            << " px; refined: " << after.observations << " observations, RMS error " << after.rms_px
            << " px" << std::endl;
  EXPECT_GT(static_cast<double>(after.observations),
            0.9 * static_cast<double>(before.observations));
  EXPECT_LT(after.rms_px, 0.4 * before.rms_px);
  // Off, or without the images, nothing moves.
  FeatureOptions off;
  off.refine_radius_px = 0;
  const std::vector<Track> same = RefineTracks(g.features, sift, guide, off);
  ASSERT_EQ(same.size(), sift.size());
  EXPECT_EQ(same[0].seen[1].pixel, sift[0].seen[1].pixel);
  std::vector<ViewFeatures> dropped = g.features;
  DropImages(dropped);
  const std::vector<Track> unrefined = RefineTracks(dropped, sift, guide, FeatureOptions{});
  ASSERT_EQ(unrefined.size(), sift.size());
  EXPECT_EQ(unrefined[0].seen[1].pixel, sift[0].seen[1].pixel);
}

TEST(Features, KeepTheirImageOnlyWhenTheirTracksAreToBeRefined) {
  cv::Mat image(240, 320, CV_8U);
  cv::RNG(7).fill(image, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(image, image, cv::Size(0, 0), 2);
  auto kept = DetectFeatures(image, FeatureOptions{});
  ASSERT_TRUE(kept.ok());
  EXPECT_FALSE(kept->points.empty());
  EXPECT_EQ(kept->image.size(), image.size());
  FeatureOptions matched_only;
  matched_only.refine_radius_px = 0;
  auto bare = DetectFeatures(image, matched_only);
  ASSERT_TRUE(bare.ok());
  EXPECT_EQ(bare->points.size(), kept->points.size());
  EXPECT_TRUE(bare->image.empty());
}

TEST(Features, AnEmptyOrColourImageIsRefused) {
  EXPECT_EQ(DetectFeatures(cv::Mat(), FeatureOptions{}).error().code, ErrorCode::kInvalidArgument);
  EXPECT_EQ(DetectFeatures(cv::Mat(10, 10, CV_8UC3), FeatureOptions{}).error().code,
            ErrorCode::kInvalidArgument);
}

}  // namespace
}  // namespace pthead::calib
