// The process startup_bench compares pthead-calibrate with: OpenCV alone
// solving the same session, calibrateCamera then calibrateHandEye (the
// robot poses by the ideal kinematics of conventions.md), reading images
// with imgcodecs and finding the chessboard with OpenCV's own detector.
// Prints ku and the hand-eye translation; exit 1 on a bad session.
#include <Eigen/Core>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#ifdef PTHEAD_REFERENCE_READS_IMAGES
#include <opencv2/imgcodecs.hpp>
#endif
#include <opencv2/imgproc.hpp>
#include <vector>

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: opencv_reference SESSION_DIR\n";
    return 2;
  }
  const std::filesystem::path dir(argv[1]);
  std::ifstream in(dir / "session.json");
  const nlohmann::json s = nlohmann::json::parse(in, nullptr, false);
  if (s.is_discarded()) return 1;
  const nlohmann::json& chart = s["chart"];
  std::vector<cv::Point3f> grid;
  cv::Size pattern;
  if (chart["type"] == "chessboard") {
    pattern = cv::Size(chart["inner_corners"][0], chart["inner_corners"][1]);
    const float sq = chart["square_size_m"];
    for (int j = 0; j < pattern.height; ++j) {
      for (int i = 0; i < pattern.width; ++i)
        grid.emplace_back(static_cast<float>(i) * sq, static_cast<float>(j) * sq, 0.0f);
    }
  } else {
    for (const auto& p : chart["points"]) grid.emplace_back(p[0], p[1], p[2]);
  }
  const double step = s["step_deg"].get<double>() * M_PI / 180;
  std::vector<std::vector<cv::Point3f>> object;
  std::vector<std::vector<cv::Point2f>> image;
  std::vector<cv::Mat> R_gripper2base, t_gripper2base;
  for (const auto& v : s["views"]) {
    std::vector<cv::Point2f> corners;
    if (!v.contains("points")) {
#ifdef PTHEAD_REFERENCE_READS_IMAGES
      const cv::Mat grey =
          cv::imread((dir / v["image"].get<std::string>()).string(), cv::IMREAD_GRAYSCALE);
#else
      const cv::Mat grey;  // opencv_points_reference: measured points only
#endif
      if (grey.empty() || !cv::findChessboardCorners(grey, pattern, corners)) return 1;
      cv::cornerSubPix(grey, corners, cv::Size(5, 5), cv::Size(-1, -1),
                       cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-3));
      object.push_back(grid);
    } else {
      for (const auto& p : v["points"]["image"]) corners.emplace_back(p[0], p[1]);
      std::vector<cv::Point3f> world;  // the view's own, when it has them
      for (const auto& p : v["points"].value("world", nlohmann::json::array()))
        world.emplace_back(p[0], p[1], p[2]);
      object.push_back(world.empty() ? grid : world);
    }
    image.push_back(corners);
    // base_from_robot = Ry(pan) Rx(tilt) (conventions.md, ideal axes).
    const double pan = v["pan_steps"].get<double>() * step,
                 tilt = v["tilt_steps"].get<double>() * step;
    Eigen::Matrix3d Ry, Rx;
    Ry << std::cos(pan), 0, std::sin(pan), 0, 1, 0, -std::sin(pan), 0, std::cos(pan);
    Rx << 1, 0, 0, 0, std::cos(tilt), -std::sin(tilt), 0, std::sin(tilt), std::cos(tilt);
    cv::Mat R;
    cv::eigen2cv(Eigen::Matrix3d(Ry * Rx), R);
    R_gripper2base.push_back(R);
    t_gripper2base.push_back(cv::Mat::zeros(3, 1, CV_64F));
  }
  cv::Mat K, D;
  std::vector<cv::Mat> rvecs, tvecs;
  const cv::Size size(s["image_size"][0], s["image_size"][1]);
  const double rms = cv::calibrateCamera(
      object, image, size, K, D, rvecs, tvecs,
      cv::CALIB_FIX_K1 | cv::CALIB_FIX_K2 | cv::CALIB_FIX_K3 | cv::CALIB_ZERO_TANGENT_DIST);
  std::vector<cv::Mat> R_target2cam;
  for (const auto& r : rvecs) {
    cv::Mat R;
    cv::Rodrigues(r, R);
    R_target2cam.push_back(R);
  }
  cv::Mat R_cam2gripper, t_cam2gripper;
  cv::calibrateHandEye(R_gripper2base, t_gripper2base, R_target2cam, tvecs, R_cam2gripper,
                       t_cam2gripper);
  std::cout << "rms " << rms << " px, ku " << K.at<double>(0, 0) << " px, hand-eye t "
            << t_cam2gripper.t() << "\n";
  return 0;
}
