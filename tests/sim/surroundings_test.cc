// The simulated head's surroundings (surroundings.h): rays meet the nearest
// surface; the rendered image is where the camera model puts the scene; a
// detailed texture gives hundreds of features a view that match across a
// turn of the head, a blank one none, a repetitive one few that match.
#include "pthead/sim/surroundings.h"

#include <gtest/gtest.h>

#include <opencv2/features2d.hpp>

#include "pthead/sim/camera.h"
#include "pthead/sim/config.h"
#include "pthead/sim/pan_tilt.h"

namespace pthead::sim {
namespace {

using Eigen::Vector3d;
using nlohmann::json;

const calib::ImageSize kSize{640, 480};
constexpr size_t kFarWall = 6;  // after the three boxes' two faces each
const calib::Intrinsics kIntrinsics{700, 700, 320, 240, 0, {-0.05, 0.01, 0, 0, 0}};

// The camera at (pan, tilt) degrees on the ideal head, 5 cm above the axes.
calib::Rigid CameraFromBase(double pan_deg, double tilt_deg) {
  const calib::Rigid camera_from_robot{Eigen::Matrix3d::Identity(), Vector3d(0, 0.05, -0.03)};
  return camera_from_robot *
         calib::BaseFromRobot(calib::DegToRad(pan_deg), calib::DegToRad(tilt_deg)).Inverse();
}

cv::Mat Image(const Surroundings& scene, double pan_deg, double tilt_deg,
              int view) {  // a second a view
  RenderOptions o;
  o.supersampling = 2;
  o.noise_sigma = 0.01;
  o.seed = static_cast<std::uint64_t>(view + 1);
  cv::Mat reflectance;
  EXPECT_TRUE(RenderSurroundings(scene, kIntrinsics, kSize, CameraFromBase(pan_deg, tilt_deg), view,
                                 o, &reflectance)
                  .ok());
  auto image = Expose(reflectance, o);
  EXPECT_TRUE(image.ok());
  return *image;
}

TEST(Surroundings, ARayMeetsTheNearestSurface) {
  const Surroundings near = NearSurroundings(1);
  // Straight ahead from the origin: the far wall at 3 m, 3.5 m along it.
  auto hit = Trace(near, Vector3d::Zero(), Vector3d::UnitZ());
  ASSERT_TRUE(hit.has_value());
  EXPECT_NEAR(hit->distance, 3.0, 1e-12);
  EXPECT_NEAR(hit->s, 3.5, 1e-12);
  EXPECT_NEAR(hit->t, 2.5, 1e-12);
  // Towards the first box's front (x -0.70..-0.15, y -0.25..0.45 at 1 m).
  hit = Trace(near, Vector3d::Zero(), Vector3d(-0.4, 0.1, 1.0).normalized());
  ASSERT_TRUE(hit.has_value());
  EXPECT_EQ(hit->surface, 0u);
  EXPECT_NEAR(hit->distance, Vector3d(-0.4, 0.1, 1.0).norm(), 1e-12);
  // Backwards: nothing behind the base.
  EXPECT_FALSE(Trace(near, Vector3d::Zero(), -Vector3d::UnitZ()).has_value());
}

// Each pixel shows the point its ray meets, as the camera model images it.
TEST(Surroundings, ThePixelsAreWhereTheCameraModelPutsThePoints) {
  const Surroundings near = NearSurroundings(2);
  const calib::Rigid camera_from_base = CameraFromBase(10, -5);
  RenderOptions one;
  one.supersampling = 1;  // the sample at the pixel's centre
  cv::Mat reflectance;
  ASSERT_TRUE(
      RenderSurroundings(near, kIntrinsics, kSize, camera_from_base, 0, one, &reflectance).ok());
  const calib::Rigid base_from_camera = camera_from_base.Inverse();
  int checked = 0;
  for (const auto& [i, j] : std::vector<std::pair<int, int>>{{5, 5}, {600, 30}, {320, 400}}) {
    // The far wall (z = 3 in the base) along pixel (i, j)'s ray, found here
    // without the renderer's tracing.
    const Eigen::Vector2d xy = calib::Unproject(kIntrinsics, {i, j});
    const Vector3d ray = base_from_camera.R * Vector3d(xy.x(), xy.y(), 1);
    const double along = (3.0 - base_from_camera.t.z()) / ray.z();
    const Vector3d p = base_from_camera.t + along * ray;
    const Eigen::Vector2d uv = calib::Project(kIntrinsics, camera_from_base * p);
    EXPECT_NEAR(uv.x(), i, 1e-6);
    EXPECT_NEAR(uv.y(), j, 1e-6);
    auto hit = Trace(near, base_from_camera.t, ray.normalized());
    ASSERT_TRUE(hit.has_value());
    if (hit->surface != kFarWall) continue;  // a box or another wall in front
    ++checked;
    EXPECT_NEAR(reflectance.at<float>(j, i), Albedo(near, kFarWall, p.x() + 3.5, p.y() + 2.5, 0),
                1e-5);
  }
  EXPECT_GE(checked, 2);
}

TEST(Surroundings, ADetailedSceneGivesFeaturesThatMatchAcrossATurn) {
  auto sift = cv::SIFT::create();
  auto matched = [&](const Surroundings& scene, std::vector<cv::KeyPoint>* first) {
    const cv::Mat a = Image(scene, 0, 0, 0), b = Image(scene, 3, 2, 1);
    std::vector<cv::KeyPoint> kb;
    cv::Mat da, db;
    sift->detectAndCompute(a, cv::noArray(), *first, da);
    sift->detectAndCompute(b, cv::noArray(), kb, db);
    if (da.empty() || db.empty()) return 0;
    std::vector<std::vector<cv::DMatch>> knn;
    cv::BFMatcher(cv::NORM_L2).knnMatch(da, db, knn, 2);
    int good = 0;
    for (const auto& m : knn) good += m.size() == 2 && m[0].distance < 0.75f * m[1].distance;
    return good;
  };
  std::vector<cv::KeyPoint> keys;
  const int detailed = matched(NearSurroundings(3), &keys);
  int quadrants[4] = {0, 0, 0, 0};
  for (const cv::KeyPoint& k : keys) {
    ++quadrants[(2 * k.pt.x > static_cast<float>(kSize.width) ? 1 : 0) +
                (2 * k.pt.y > static_cast<float>(kSize.height) ? 2 : 0)];
  }
  std::cout << keys.size() << " features, " << detailed << " matched by the ratio test; "
            << "quadrants " << quadrants[0] << " " << quadrants[1] << " " << quadrants[2] << " "
            << quadrants[3] << std::endl;
  EXPECT_GT(keys.size(), 300u);
  for (int q : quadrants) EXPECT_GT(q, 30);
  EXPECT_GT(detailed, 150);
  // Far: the same.
  EXPECT_GT(matched(FarSurroundings(3), &keys), 150);

  Surroundings blank = NearSurroundings(3);
  blank.texture = Texture::kBlank;
  matched(blank, &keys);
  EXPECT_LT(keys.size(), 20u);
  Surroundings repetitive = NearSurroundings(3);
  repetitive.texture = Texture::kRepetitive;
  const int repeated = matched(repetitive, &keys);
  std::cout << "repetitive: " << keys.size() << " features, " << repeated << " matched"
            << std::endl;
  EXPECT_LT(repeated, detailed / 4);
}

TEST(Surroundings, AMovingSurfaceSlidesFromViewToViewAndTheRestStays) {
  const Surroundings s = NearSurroundings(4, 0.2);  // 3 of its 11 surfaces
  ASSERT_EQ(s.surfaces.size(), 11u);
  for (size_t k = 0; k < s.surfaces.size(); ++k) EXPECT_EQ(s.surfaces[k].moves, k < 3) << k;
  EXPECT_DOUBLE_EQ(Albedo(s, 0, 0.1, 0.1, 1), Albedo(s, 0, 0.1 + s.moving_speed_m_s, 0.1, 0));
  EXPECT_DOUBLE_EQ(Albedo(s, kFarWall, 1.0, 1.0, 0), Albedo(s, kFarWall, 1.0, 1.0, 5));
  EXPECT_NE(Albedo(s, 0, 0.1, 0.1, 0), Albedo(s, 0, 0.1, 0.1, 1));
  for (double v : {Albedo(s, 3, 0.3, 0.7, 0), Albedo(s, 4, 2.0, 0.2, 0)}) {
    EXPECT_GE(v, 0.1);
    EXPECT_LE(v, 0.9);
  }
}

// sim.scene in the daemon's config: the camera renders the surroundings
// instead of the chart; a typo or a value out of range is refused by name.
TEST(Surroundings, SimSceneInTheConfigIsWhatTheCameraSees) {
  nlohmann::json config = {{"sim",
                            {{"image_size", {640, 480}},
                             {"scene",
                              {{"surroundings", "far"},
                               {"texture", "detailed"},
                               {"seed", 7},
                               {"moving_fraction", 0.2}}}}}};
  auto parsed = SimConfigFromJson(config, "head.json");
  ASSERT_TRUE(parsed.ok()) << parsed.error().message;
  ASSERT_TRUE(parsed->camera.surroundings.has_value());
  EXPECT_EQ(parsed->camera.surroundings->seed, 7u);
  EXPECT_TRUE(parsed->camera.surroundings->surfaces[0].moves);
  EXPECT_EQ(parsed->camera.surroundings->texture, Texture::kDetailed);
  EXPECT_FALSE(SimConfigFromJson({{"sim", json::object()}}, "h")->camera.surroundings.has_value());
  for (const auto& [bad, words] : std::vector<std::pair<nlohmann::json, std::string>>{
           {{{"surroundings", "middle"}}, "$.sim.scene.surroundings: expected \"near\" or \"far\""},
           {{{"texture", "plaid"}}, "$.sim.scene.texture: expected"},
           {{{"moving_fraction", 2}}, "$.sim.scene.moving_fraction: expected a number from 0 to 1"},
           {{{"sead", 1}}, "did you mean seed?"}}) {
    auto refused = SimConfigFromJson({{"sim", {{"scene", bad}}}}, "head.json");
    ASSERT_FALSE(refused.ok()) << bad.dump();
    EXPECT_NE(refused.error().message.find(words), std::string::npos) << refused.error().message;
  }

  SimPanTiltUnit unit(SimPanTiltConfig{});
  ASSERT_TRUE(unit.Open().ok());
  SimCameraConfig cc = parsed->camera;
  cc.time_scale = 10;
  SimCamera camera(cc, parsed->scene, RenderOptions{}, unit);
  ASSERT_TRUE(camera.Start().ok());
  auto frame = camera.NextQueued(std::chrono::milliseconds(2000));
  ASSERT_TRUE(frame.ok()) << frame.error().message;
  std::vector<cv::KeyPoint> keys;
  cv::SIFT::create()->detect(frame->image, keys);
  EXPECT_GT(keys.size(), 300u);
}

}  // namespace
}  // namespace pthead::sim
