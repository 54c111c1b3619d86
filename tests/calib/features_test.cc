// Scene features (features.h) on the simulated head's surroundings: found
// spread over each view, matched between views guided by the head's
// rotation, at positions that agree with the true geometry to a fraction of
// a pixel, and joined into tracks across a grid of views.
#include "pthead/calib/features.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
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

// A smooth texture: Gaussian blobs, 2.5 to 5 px wide, from a seed.
struct Blobs {
  std::vector<Eigen::Vector3d> blobs;  // x, y, width
  std::vector<double> heights;
  explicit Blobs(int n, unsigned seed) {
    cv::RNG rng(seed);
    for (int k = 0; k < n; ++k) {
      blobs.emplace_back(rng.uniform(-40.0, 440.0), rng.uniform(-40.0, 440.0),
                         rng.uniform(2.5, 5.0));
      heights.push_back(rng.uniform(-60.0, 60.0));
    }
  }
  [[nodiscard]] double operator()(const Eigen::Vector2d& q) const {
    double v = 128;
    for (size_t k = 0; k < blobs.size(); ++k) {
      const double d2 = (q - blobs[k].head<2>()).squaredNorm();
      const double w = blobs[k].z();
      if (d2 < 36 * w * w) v += heights[k] * std::exp(-d2 / (2 * w * w));
    }
    return v;
  }
};

// A 400 x 400 8-bit view of the texture: each pixel q shows it at a_of(q).
cv::Mat Imaged(const Blobs& texture, const std::function<Eigen::Vector2d(Eigen::Vector2d)>& a_of) {
  cv::Mat image(400, 400, CV_8U);
  for (int y = 0; y < image.rows; ++y) {
    for (int x = 0; x < image.cols; ++x) {
      image.at<std::uint8_t>(y, x) = cv::saturate_cast<std::uint8_t>(texture(a_of({x, y})));
    }
  }
  return image;
}

TEST(Features, RefinementFollowsTheGuidesCurvedWarpNotJustItsTangent) {
  // A camera (f 300 px) turned 25 degrees about y and 10 about x: view b is
  // view a's homography, strongly curved over a patch. Registered with its
  // tangent alone, the patch lands 0.04 px off on average, the same way
  // across the image (the curvature times the patch's second moment);
  // with the whole map, 0.001.
  const Eigen::Matrix3d K = (Eigen::Matrix3d() << 300, 0, 200, 0, 300, 200, 0, 0, 1).finished();
  const Eigen::Matrix3d R = (Eigen::AngleAxisd(DegToRad(25), Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(DegToRad(10), Eigen::Vector3d::UnitX()))
                                .toRotationMatrix();
  const Eigen::Matrix3d H = K * R * K.inverse(), Hinv = H.inverse();
  auto apply = [](const Eigen::Matrix3d& M, const Eigen::Vector2d& q) {
    return Eigen::Vector2d((M * q.homogeneous()).hnormalized());
  };
  const ViewGuide guide = [&](int a, int, const Eigen::Vector2d& q) {
    return apply(a == 0 ? H : Hinv, q);
  };
  const Blobs texture(4000, 11);
  std::vector<ViewFeatures> views(2);
  views[1].image = Imaged(texture, [&](Eigen::Vector2d q) { return apply(Hinv, q); });
  auto found =
      DetectFeatures(Imaged(texture, [](Eigen::Vector2d q) { return q; }), FeatureOptions{});
  ASSERT_TRUE(found.ok());
  views[0] = std::move(*found);
  std::vector<Track> tracks;
  for (const Eigen::Vector2d& q : views[0].points) {
    const Eigen::Vector2d b = apply(H, q);
    const auto outside = [](const Eigen::Vector2d& p) {
      return (p.array() < 30).any() || (p.array() > 370).any();
    };
    if (outside(q) || outside(b)) continue;
    tracks.push_back({{{0, q}, {1, b + Eigen::Vector2d(0.3, -0.2)}}});
  }
  ASSERT_GT(tracks.size(), 100u);
  const std::vector<Track> refined = RefineTracks(views, tracks, guide, FeatureOptions{});
  ASSERT_GT(refined.size(), tracks.size() * 9 / 10);
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  double ss = 0;
  for (const Track& t : refined) {
    const Eigen::Vector2d error = t.seen[1].pixel - apply(H, t.seen[0].pixel);
    mean += error;
    ss += error.squaredNorm();
  }
  const auto n = static_cast<double>(refined.size());
  mean /= n;
  std::cout << refined.size() << " of " << tracks.size() << " tracks refined: mean error ("
            << mean.transpose() << ") px, RMS " << std::sqrt(ss / n) << " px" << std::endl;
  EXPECT_LT(mean.norm(), 0.005);
  EXPECT_LT(std::sqrt(ss / n), 0.02);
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
