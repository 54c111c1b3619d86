// The simulated head's ground truth and what its camera sees: chart points
// projected exactly (with optional noise), or whole images rendered by ray
// casting with supersampling.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "pthead/calib/camera_model.h"
#include "pthead/calib/kinematics.h"
#include "pthead/calib/problem.h"
#include "pthead/result.h"

namespace pthead::sim {

// Ground truth in the terms of conventions.md.
struct Scene {
  calib::ImageSize image_size{1280, 960};
  calib::Intrinsics intrinsics{1400, 1400, 640, 480, 0, {}};
  calib::Rigid camera_from_robot{Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.0, 0.05, -0.03)};
  calib::Rigid base_from_world{Eigen::Matrix3d::Identity(), Eigen::Vector3d(-0.1, -0.07, 1.0)};
  calib::Chart chart{calib::Chart::Type::kChessboard, 9, 6, 0.025, {}};

  // camera_from_world at a robot pose: camera_from_robot * robot_from_base *
  // base_from_world.
  [[nodiscard]] calib::Rigid CameraFromWorld(const calib::Rigid& base_from_robot) const;
};

enum class PointNoise {
  kGaussian,      // zero-mean N(0, sigma^2) on u and v
  kUniformPaper,  // the paper's uniform [0, k] on u and v (biased by k/2)
};

// A calibration problem from exact projections at the given robot poses,
// with noise of `sigma_px` (Gaussian sigma, or the paper's k). Seeded.
calib::Problem ProjectViews(const Scene& scene, const std::vector<calib::Rigid>& base_from_robot,
                            double sigma_px, std::uint64_t seed,
                            PointNoise noise = PointNoise::kGaussian);

// The paper's sequence from (pan0, tilt0): tilt +motion, then pan +motion,
// each rounded to whole steps (conventions.md): the angles, and the ideal
// kinematics' poses at them.
std::vector<calib::PanTilt> PaperAngles(double pan0_deg, double tilt0_deg, double motion_deg,
                                        double step_deg);
std::vector<calib::Rigid> PaperSequence(double pan0_deg, double tilt0_deg, double motion_deg,
                                        double step_deg);

// Sample (a, b) of an n-rooks lattice over a pixel, as offsets in [0, 1):
// n*n samples with n*n distinct x and y offsets, so that edges along the
// pixel grid resolve to 1/n^2 too (a regular grid resolves them to 1/n).
Eigen::Vector2d RooksSample(int a, int b, int n);

struct RenderOptions {
  int supersampling = 8;                              // samples per pixel side on edges
  double blur_sigma_px = 0.5;                         // optical blur (Gaussian), 0 for none
  double noise_sigma = 0.0;                           // sensor noise, fraction of full scale
  int bit_depth = 8;                                  // 8 or 16
  double black = 0.1, white = 0.9, background = 0.5;  // reflectances
  int margin_squares = 1;                             // white border around the chessboard
  double dot_radius_m = 0.003;                        // the dots of a points chart
  std::uint64_t seed = 1;
};

// Images kept from frame to frame: fresh multi-megabyte images cost more in
// first-touch page faults than rendering into them does.
struct RenderBuffers {
  cv::Mat reflectance, sum, sensor, noise;
};

// Renders the chart as seen from camera_from_world, grey CV_8U or CV_16U (a
// chessboard, or a points chart as dark dots centred on its points):
// RenderReflectance (the scene, CV_32F in [0, 1], supersampled) then Expose
// (optical blur, sensor noise, quantisation). Buffers are optional.
Result<cv::Mat> Render(const Scene& scene, const calib::Rigid& camera_from_world,
                       const RenderOptions& options, RenderBuffers* buffers = nullptr);
// Into *out (reallocated only when its size or type differs).
Status RenderReflectance(const Scene& scene, const calib::Rigid& camera_from_world,
                         const RenderOptions& options, cv::Mat* out);
Result<cv::Mat> Expose(const cv::Mat& reflectance, const RenderOptions& options,
                       RenderBuffers* buffers = nullptr);

}  // namespace pthead::sim
