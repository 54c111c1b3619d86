// What the simulated head sees without a chart (issue 38): static textured
// surfaces fixed to the base frame, walls and boxes at given distances,
// each textured from a seed with detail at several scales so that a
// feature detector finds hundreds of points a view. Rendered through the
// camera model as the chart is (RenderOptions' supersampling; Expose adds
// blur and noise), from the camera's true pose on the true axes.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <optional>
#include <vector>

#include "pthead/calib/camera_model.h"
#include "pthead/calib/problem.h"
#include "pthead/calib/rigid.h"
#include "pthead/result.h"
#include "pthead/sim/scene.h"

namespace pthead::sim {

// A rectangle in the base frame: a corner and its two edges from it
// (metres). Texture coordinates (s, t) run along the edges, in metres.
struct Surface {
  Eigen::Vector3d corner = Eigen::Vector3d::Zero();
  Eigen::Vector3d edge_s = Eigen::Vector3d::UnitX(), edge_t = Eigen::Vector3d::UnitY();
  // A fault: its texture slides along s at Surroundings::moving_speed_m_s
  // (a moving object).
  bool moves = false;
};

enum class Texture {
  kDetailed,    // blobs and edges at scales from 4 mm to 2 m, from the seed
  kBlank,       // one grey: nothing to find
  kRepetitive,  // one pattern repeated every 10 cm: nothing to tell apart
};

struct Surroundings {
  std::vector<Surface> surfaces;
  Texture texture = Texture::kDetailed;
  std::uint64_t seed = 1;
  double moving_speed_m_s = 0.05;
  double background = 0.5;  // where a ray meets nothing
};

// Walls and boxes from 1 to 3 m ("near") or 5 to 20 m ("far") around the
// base's +z axis, wide enough for +-45 degrees of pan and tilt; a share
// `moving_fraction` (0 to 1) of the surfaces, of the area in front first,
// moves.
Surroundings NearSurroundings(std::uint64_t seed, double moving_fraction = 0);
Surroundings FarSurroundings(std::uint64_t seed, double moving_fraction = 0);

// Where a ray from `origin` along `direction` (base frame) first meets a
// surface: which, its (s, t), and the distance along the unit direction.
struct Hit {
  size_t surface = 0;
  double s = 0, t = 0;
  double distance = 0;
};
std::optional<Hit> Trace(const Surroundings& scene, const Eigen::Vector3d& origin,
                         const Eigen::Vector3d& direction);

// The point (base frame) that `pixel` of a camera at `camera_from_base`
// sees through `intrinsics` (distortion included): the truth a feature's
// position is measured against. Nullopt where its ray meets nothing.
std::optional<Eigen::Vector3d> SeenPoint(const Surroundings& scene,
                                         const calib::Intrinsics& intrinsics,
                                         const calib::Rigid& camera_from_base,
                                         const Eigen::Vector2d& pixel);

// The reflectance (0.1 to 0.9) of a surface at (s, t), `time_s` seconds
// into the simulation (what moves has moved moving_speed_m_s * time_s).
double Albedo(const Surroundings& scene, size_t surface, double s, double t, double time_s);

// The scene's reflectance as the camera sees it from camera_from_base
// (CV_32F, the image's size, into *out): each pixel the mean of n x n
// rook's samples over its area (n = options.supersampling, at most 2), each sample's
// ray unprojected through `intrinsics` (distortion included). Expose() then
// blurs, adds noise and quantises, as for the chart.
Status RenderSurroundings(const Surroundings& scene, const calib::Intrinsics& intrinsics,
                          calib::ImageSize size, const calib::Rigid& camera_from_base,
                          double time_s, const RenderOptions& options, cv::Mat* out);

}  // namespace pthead::sim
