#include "pthead/sim/surroundings.h"

#include <algorithm>
#include <cmath>

namespace pthead::sim {

namespace {

using Eigen::Vector3d;

// A rectangle from its corner and its two edges.
Surface Rect(const Vector3d& corner, const Vector3d& s, const Vector3d& t) {
  return Surface{corner, s, t, false};
}

// A box's faces towards the base's origin (its front, and the side facing
// the axis), x0..x1, y0..y1 (y down), front at z.
void AddBox(std::vector<Surface>* out, double x0, double x1, double y0, double y1, double z,
            double depth) {
  out->push_back(Rect({x0, y0, z}, {x1 - x0, 0, 0}, {0, y1 - y0, 0}));
  const double side = x0 > 0 ? x0 : x1;  // the face nearer the z axis
  out->push_back(Rect({side, y0, z}, {0, 0, depth}, {0, y1 - y0, 0}));
}

// The first `fraction` of the surfaces (the boxes, in front) move.
Surroundings Finished(std::vector<Surface> surfaces, std::uint64_t seed, double fraction) {
  const auto moving = static_cast<size_t>(
      std::ceil(std::clamp(fraction, 0.0, 1.0) * static_cast<double>(surfaces.size()) - 1e-9));
  for (size_t k = 0; k < moving && k < surfaces.size(); ++k) surfaces[k].moves = true;
  Surroundings s;
  s.surfaces = std::move(surfaces);
  s.seed = seed;
  return s;
}

// SplitMix64's finaliser: a well-mixed 64-bit hash.
std::uint64_t Mix(std::uint64_t z) {
  z += 0x9e3779b97f4a7c15ULL;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

// A value in [0, 1) at lattice point (i, j) of noise `key`.
double Lattice(std::uint64_t key, long i, long j) {
  const std::uint64_t h = Mix(key ^ Mix(static_cast<std::uint64_t>(i) * 0x632be59bd9b4e019ULL ^
                                        static_cast<std::uint64_t>(j)));
  return static_cast<double>(h >> 11) * 0x1.0p-53;
}

// Value noise: the lattice's values, interpolated with smoothstep.
double ValueNoise(std::uint64_t key, double x, double y) {
  const double fx = std::floor(x), fy = std::floor(y);
  const auto i = static_cast<long>(fx), j = static_cast<long>(fy);
  double u = x - fx, v = y - fy;
  u = u * u * (3 - 2 * u);
  v = v * v * (3 - 2 * v);
  const double a = Lattice(key, i, j), b = Lattice(key, i + 1, j);
  const double c = Lattice(key, i, j + 1), d = Lattice(key, i + 1, j + 1);
  return (1 - v) * ((1 - u) * a + u * b) + v * ((1 - u) * c + u * d);
}

// Ten octaves from 2 m to 2 mm wavelength, of equal weight, through a
// soft threshold: blobs with edges at every scale, so that a detector finds
// features at 1 m and at 20 m alike.
double Detailed(std::uint64_t seed, size_t surface, double s, double t) {
  double sum = 0, frequency = 0.5;
  constexpr int kOctaves = 10;
  for (int k = 0; k < kOctaves; ++k) {
    const std::uint64_t key =
        Mix(seed * std::uint64_t{1315423911} + surface * std::uint64_t{2654435761} +
            static_cast<std::uint64_t>(k));
    sum += ValueNoise(key, s * frequency, t * frequency);
    frequency *= 2;
  }
  return 0.5 + 0.4 * std::tanh(12 * (sum / kOctaves - 0.5));
}

constexpr int kMostSamples = 2;

}  // namespace

Surroundings NearSurroundings(std::uint64_t seed, double moving_fraction) {
  std::vector<Surface> s;
  AddBox(&s, -0.70, -0.15, -0.25, 0.45, 1.0, 0.4);
  AddBox(&s, 0.25, 0.85, -0.55, 0.15, 1.6, 0.5);
  AddBox(&s, -1.30, -0.60, -0.90, -0.30, 2.2, 0.5);
  s.push_back(Rect({-3.5, -2.5, 3.0}, {7.0, 0, 0}, {0, 5.0, 0}));  // the far wall
  s.push_back(Rect({-3.0, -2.5, 0.3}, {0, 0, 2.7}, {0, 5.0, 0}));  // left
  s.push_back(Rect({3.0, -2.5, 0.3}, {0, 0, 2.7}, {0, 5.0, 0}));   // right
  s.push_back(Rect({-3.0, 1.2, 0.3}, {6.0, 0, 0}, {0, 0, 2.7}));   // the floor
  s.push_back(Rect({-3.0, -2.0, 0.3}, {6.0, 0, 0}, {0, 0, 2.7}));  // the ceiling
  return Finished(std::move(s), seed, moving_fraction);
}

Surroundings FarSurroundings(std::uint64_t seed, double moving_fraction) {
  std::vector<Surface> s;
  AddBox(&s, -2.5, -0.5, -1.0, 1.5, 5.0, 1.0);
  AddBox(&s, 1.0, 3.5, -2.5, 0.5, 8.0, 2.0);
  AddBox(&s, -6.0, -3.0, -4.0, -1.0, 12.0, 2.0);
  s.push_back(Rect({-22, -16, 20}, {44, 0, 0}, {0, 32, 0}));  // the far wall
  s.push_back(Rect({-20, -16, 4}, {0, 0, 16}, {0, 32, 0}));   // left
  s.push_back(Rect({20, -16, 4}, {0, 0, 16}, {0, 32, 0}));    // right
  s.push_back(Rect({-20, 4, 4}, {40, 0, 0}, {0, 0, 16}));     // the ground
  return Finished(std::move(s), seed, moving_fraction);
}

std::optional<Hit> Trace(const Surroundings& scene, const Vector3d& origin,
                         const Vector3d& direction) {
  std::optional<Hit> nearest;
  for (size_t k = 0; k < scene.surfaces.size(); ++k) {
    const Surface& f = scene.surfaces[k];
    const Vector3d normal = f.edge_s.cross(f.edge_t);
    const double along = normal.dot(direction);
    if (std::abs(along) < 1e-12) continue;  // parallel
    const double distance = normal.dot(f.corner - origin) / along;
    if (!(distance > 1e-6) || (nearest && distance >= nearest->distance)) continue;
    const Vector3d q = origin + distance * direction - f.corner;
    const double a = q.dot(f.edge_s) / f.edge_s.squaredNorm();
    const double b = q.dot(f.edge_t) / f.edge_t.squaredNorm();
    if (a < 0 || a > 1 || b < 0 || b > 1) continue;
    nearest = Hit{k, a * f.edge_s.norm(), b * f.edge_t.norm(), distance};
  }
  return nearest;
}

std::optional<Vector3d> SeenPoint(const Surroundings& scene, const calib::Intrinsics& intrinsics,
                                  const calib::Rigid& camera_from_base,
                                  const Eigen::Vector2d& pixel) {
  const calib::Rigid base_from_camera = camera_from_base.Inverse();
  const Eigen::Vector2d xy = calib::Unproject(intrinsics, pixel);
  const Vector3d ray = (base_from_camera.R * Vector3d(xy.x(), xy.y(), 1)).normalized();
  const auto hit = Trace(scene, base_from_camera.t, ray);
  if (!hit) return std::nullopt;
  return Vector3d(base_from_camera.t + hit->distance * ray);
}

double Albedo(const Surroundings& scene, size_t surface, double s, double t, double time_s) {
  if (scene.surfaces[surface].moves) s += time_s * scene.moving_speed_m_s;
  switch (scene.texture) {
    case Texture::kBlank:
      return 0.6;
    case Texture::kRepetitive: {
      constexpr double kPeriod = 0.1;
      return 0.5 + 0.4 * std::tanh(4 * std::sin(2 * calib::kPi * s / kPeriod) *
                                   std::sin(2 * calib::kPi * t / kPeriod));
    }
    case Texture::kDetailed:
      break;
  }
  return Detailed(scene.seed, surface, s, t);
}

Status RenderSurroundings(const Surroundings& scene, const calib::Intrinsics& k,
                          calib::ImageSize size, const calib::Rigid& camera_from_base,
                          double time_s, const RenderOptions& o, cv::Mat* out) {
  if (size.width <= 0 || size.height <= 0) {
    return MakeError(ErrorCode::kInvalidArgument, "the image size must be positive");
  }
  const calib::Rigid base_from_camera = camera_from_base.Inverse();
  // At most 2 x 2 samples: every pixel of a textured scene needs them (a
  // chart only its edges'), and a 1280 x 960 frame takes about a second so.
  const int n = std::clamp(o.supersampling, 1, kMostSamples);
  out->create(size.height, size.width, CV_32F);
  cv::Mat& img = *out;
  cv::parallel_for_(cv::Range(0, size.height), [&](const cv::Range& rows) {
    for (int j = rows.start; j < rows.end; ++j) {
      float* row = img.ptr<float>(j);
      for (int i = 0; i < size.width; ++i) {
        double sum = 0;
        for (int b = 0; b < n; ++b) {
          for (int a = 0; a < n; ++a) {
            const Eigen::Vector2d f = RooksSample(a, b, n);
            const Eigen::Vector2d xy = calib::Unproject(k, {i - 0.5 + f.x(), j - 0.5 + f.y()});
            const Vector3d ray = base_from_camera.R * Vector3d(xy.x(), xy.y(), 1).normalized();
            const auto hit = Trace(scene, base_from_camera.t, ray);
            sum += hit ? Albedo(scene, hit->surface, hit->s, hit->t, time_s) : scene.background;
          }
        }
        row[i] = static_cast<float>(sum / (n * n));
      }
    }
  });
  return {};
}

}  // namespace pthead::sim
