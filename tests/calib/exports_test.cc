// Exports read back with the library that owns each format: OpenCV's
// FileStorage, yaml-cpp for ROS's camera_info, and the numbers of the tf
// lines and the URDF joint (read with a stream: std::regex trips GCC 12's
// -Wmaybe-uninitialized under AddressSanitizer).
#include "pthead/calib/exports.h"

#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <Eigen/Geometry>
#include <cmath>
#include <opencv2/core.hpp>
#include <sstream>

namespace pthead::calib {
namespace {

CalibrationFile Example() {
  CalibrationFile c;
  c.created = "2026-12-16T18:00:00.000Z";
  c.image_size = {1280, 960};
  Solution& s = c.solution;
  s.calibration.intrinsics = {1400.5,   1390.25, 645.125,
                              470.0625, 0.5,     {-0.1, 0.02, 0.001, -0.0005, 0.003}};
  s.calibration.camera_from_robot = {RotationFromVector(Eigen::Vector3d(0.01, -0.2, 0.03)),
                                     Eigen::Vector3d(0.012, 0.05, -0.031)};
  s.report.rms_px = 0.042;
  return c;
}

TEST(Exports, OpenCvReadsItsFileStorageBack) {
  const CalibrationFile c = Example();
  auto text = Export(c, ExportFormat::kOpenCv);
  ASSERT_TRUE(text.ok());
  cv::FileStorage fs(*text, cv::FileStorage::READ | cv::FileStorage::MEMORY);
  ASSERT_TRUE(fs.isOpened());
  EXPECT_EQ(static_cast<int>(fs["image_width"]), 1280);
  EXPECT_EQ(static_cast<int>(fs["image_height"]), 960);
  cv::Mat K, D, T;
  fs["camera_matrix"] >> K;
  fs["distortion_coefficients"] >> D;
  fs["camera_from_robot"] >> T;
  ASSERT_EQ(K.rows, 3);
  ASSERT_EQ(K.cols, 3);
  const Intrinsics& k = c.solution.calibration.intrinsics;
  EXPECT_EQ(K.at<double>(0, 0), k.ku);
  EXPECT_EQ(K.at<double>(0, 1), k.skew);
  EXPECT_EQ(K.at<double>(0, 2), k.u0);
  EXPECT_EQ(K.at<double>(1, 1), k.kv);
  EXPECT_EQ(K.at<double>(1, 2), k.v0);
  EXPECT_EQ(K.at<double>(2, 2), 1.0);
  ASSERT_EQ(D.rows, 1);
  ASSERT_EQ(D.cols, 5);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(D.at<double>(0, i), k.distortion[static_cast<size_t>(i)]);
  ASSERT_EQ(T.rows, 4);
  ASSERT_EQ(T.cols, 4);
  const Rigid& cr = c.solution.calibration.camera_from_robot;
  for (int r = 0; r < 3; ++r) {
    for (int col = 0; col < 3; ++col) EXPECT_EQ(T.at<double>(r, col), cr.R(r, col));
    EXPECT_EQ(T.at<double>(r, 3), cr.t(r));
  }
  EXPECT_EQ(T.at<double>(3, 3), 1.0);
  EXPECT_EQ(static_cast<double>(fs["rms_px"]), 0.042);
}

TEST(Exports, RosCameraInfoReadsBackWithYamlCpp) {
  const CalibrationFile c = Example();
  auto text = Export(c, ExportFormat::kRos, {"head_cam", "a", "b"});
  ASSERT_TRUE(text.ok());
  const YAML::Node y = YAML::Load(*text);
  EXPECT_EQ(y["image_width"].as<int>(), 1280);
  EXPECT_EQ(y["image_height"].as<int>(), 960);
  EXPECT_EQ(y["camera_name"].as<std::string>(), "head_cam");
  EXPECT_EQ(y["distortion_model"].as<std::string>(), "plumb_bob");
  const Intrinsics& k = c.solution.calibration.intrinsics;
  auto matrix = [&](const char* key, int rows, int cols) {
    EXPECT_EQ(y[key]["rows"].as<int>(), rows) << key;
    EXPECT_EQ(y[key]["cols"].as<int>(), cols) << key;
    return y[key]["data"].as<std::vector<double>>();
  };
  EXPECT_EQ(matrix("camera_matrix", 3, 3),
            (std::vector<double>{k.ku, k.skew, k.u0, 0, k.kv, k.v0, 0, 0, 1}));
  EXPECT_EQ(matrix("distortion_coefficients", 1, 5),
            std::vector<double>(k.distortion.begin(), k.distortion.end()));
  EXPECT_EQ(matrix("rectification_matrix", 3, 3), (std::vector<double>{1, 0, 0, 0, 1, 0, 0, 0, 1}));
  EXPECT_EQ(matrix("projection_matrix", 3, 4),
            (std::vector<double>{k.ku, k.skew, k.u0, 0, 0, k.kv, k.v0, 0, 0, 0, 1, 0}));
  EXPECT_FALSE(Export(c, ExportFormat::kRos, {"head cam", "a", "b"}).ok());
  EXPECT_FALSE(Export(c, ExportFormat::kRos, {"", "a", "b"}).ok());
  // Names a YAML reader would take for a number, a boolean or null stay
  // strings; others are written plain, as ROS writes them.
  for (const char* name : {"123", "yes", "Off", "null", "0x1F", "_cam"}) {
    auto named = Export(c, ExportFormat::kRos, {name, "a", "b"});
    ASSERT_TRUE(named.ok()) << name;
    const YAML::Node node = YAML::Load(*named)["camera_name"];
    EXPECT_EQ(node.Tag(), "!") << name << " is written plain: " << *named;
    EXPECT_EQ(node.as<std::string>(), name);
  }
  EXPECT_NE(text->find("camera_name: head_cam\n"), std::string::npos);
}

// `n` numbers read from `text` after the first `marker` (empty when absent).
std::vector<double> NumbersAfter(const std::string& text, const std::string& marker, int n) {
  const size_t at = text.find(marker);
  if (at == std::string::npos) return {};
  std::istringstream in(text.substr(at + marker.size()));
  std::vector<double> v(static_cast<size_t>(n));
  for (double& x : v) in >> x;
  return in ? v : std::vector<double>{};
}

// The value after each "--flag " of a command line.
double Flag(const std::string& text, const std::string& flag) {
  const auto v = NumbersAfter(text, " --" + flag + " ", 1);
  return v.empty() ? std::nan("") : v[0];
}

// robot_from_camera: the camera's pose in the robot frame, three ways.
TEST(Exports, TfIsTheCamerasPoseInTheRobotFrame) {
  const CalibrationFile c = Example();
  auto text = Export(c, ExportFormat::kTf, {"x", "tilt_link", "cam/optical"});
  ASSERT_TRUE(text.ok());
  const Rigid want = c.solution.calibration.camera_from_robot.Inverse();
  // ROS 1: x y z qx qy qz qw parent child.
  const std::vector<double> ros1 =
      NumbersAfter(*text, "rosrun tf2_ros static_transform_publisher ", 7);
  ASSERT_EQ(ros1.size(), 7u) << *text;
  EXPECT_NE(text->find(" tilt_link cam/optical\n"), std::string::npos) << *text;
  const Eigen::Vector3d t(ros1[0], ros1[1], ros1[2]);
  const Eigen::Quaterniond q(ros1[6], ros1[3], ros1[4], ros1[5]);
  EXPECT_LT((t - want.t).norm(), 1e-8);
  EXPECT_LT((q.toRotationMatrix() - want.R).norm(), 1e-10);
  // ROS 2: the same numbers by name.
  EXPECT_EQ(Flag(*text, "x"), t.x());
  EXPECT_EQ(Flag(*text, "z"), t.z());
  EXPECT_EQ(Flag(*text, "qx"), q.x());
  EXPECT_EQ(Flag(*text, "qw"), q.w());
  EXPECT_NE(text->find("--frame-id tilt_link --child-frame-id cam/optical\n"), std::string::npos);
  // URDF: fixed axes, R = Rz(yaw) Ry(pitch) Rx(roll).
  EXPECT_NE(text->find("<parent link=\"tilt_link\"/>\n  <child link=\"cam/optical\"/>"),
            std::string::npos)
      << *text;
  const std::vector<double> xyz = NumbersAfter(*text, "<origin xyz=\"", 3);
  const std::vector<double> rpy = NumbersAfter(*text, "rpy=\"", 3);
  ASSERT_EQ(xyz.size(), 3u) << *text;
  ASSERT_EQ(rpy.size(), 3u) << *text;
  const Eigen::Matrix3d R = (Eigen::AngleAxisd(rpy[2], Eigen::Vector3d::UnitZ()) *
                             Eigen::AngleAxisd(rpy[1], Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(rpy[0], Eigen::Vector3d::UnitX()))
                                .toRotationMatrix();
  EXPECT_LT((R - want.R).norm(), 1e-10);
  EXPECT_LT((Eigen::Vector3d(xyz[0], xyz[1], xyz[2]) - want.t).norm(), 1e-8);
  EXPECT_FALSE(Export(c, ExportFormat::kTf, {"x", "tilt link", "cam"}).ok());
}

// A camera turned by a pure yaw reads as that yaw, not as an upside-down
// camera (3.14159 -3.14159 2.64159 for -0.5 rad before).
TEST(Exports, UrdfRpyIsTheSmallestAngleForm) {
  CalibrationFile c = Example();
  c.solution.calibration.camera_from_robot =
      Rigid{RotationZ(-0.5), Eigen::Vector3d(0, 0, 0.1)}.Inverse();
  auto text = Export(c, ExportFormat::kTf, {"x", "tilt_link", "cam"});
  ASSERT_TRUE(text.ok());
  const std::vector<double> rpy = NumbersAfter(*text, "rpy=\"", 3);
  ASSERT_EQ(rpy.size(), 3u) << *text;
  EXPECT_NEAR(rpy[0], 0, 1e-12);
  EXPECT_NEAR(rpy[1], 0, 1e-12);
  EXPECT_NEAR(rpy[2], -0.5, 1e-12);
}

TEST(Exports, FormatNames) {
  for (ExportFormat f : {ExportFormat::kOpenCv, ExportFormat::kRos, ExportFormat::kTf}) {
    EXPECT_EQ(ParseExportFormat(ToString(f)), f);
  }
  EXPECT_FALSE(ParseExportFormat("yaml").has_value());
}

}  // namespace
}  // namespace pthead::calib
