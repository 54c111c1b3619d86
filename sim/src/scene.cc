#include "pthead/sim/scene.h"

#include <cmath>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#if defined(__SANITIZE_THREAD__)
#define PTHEAD_TSAN 1
#elif defined(__has_feature)
#if __has_feature(thread_sanitizer)
#define PTHEAD_TSAN 1
#endif
#endif

namespace pthead::sim {

Eigen::Vector2d RooksSample(int a, int b, int n) {
  return {(a + (b + 0.5) / n) / n, (b + (a + 0.5) / n) / n};
}

#ifdef PTHEAD_TSAN
// OpenCV's parallel_for_ runs on Debian's TBB, which is not instrumented:
// ThreadSanitizer cannot see its synchronisation and reports races inside
// it. Under TSan, OpenCV runs every function on the calling thread.
[[maybe_unused]] static const bool kOpenCvSerial = [] {
  cv::setNumThreads(0);
  return true;
}();
#endif

using calib::Rigid;

Rigid Scene::CameraFromWorld(const Rigid& base_from_robot) const {
  return camera_from_robot * base_from_robot.Inverse() * base_from_world;
}

calib::Problem ProjectViews(const Scene& scene, const std::vector<Rigid>& poses, double sigma_px,
                            std::uint64_t seed, PointNoise noise) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  calib::Problem problem;
  problem.image_size = scene.image_size;
  const auto world = scene.chart.WorldPoints();
  for (const Rigid& pose : poses) {
    calib::View v;
    v.base_from_robot = pose;
    const Rigid T = scene.CameraFromWorld(pose);
    for (const auto& p : world) {
      Eigen::Vector2d uv = calib::Project(scene.intrinsics, T * p);
      if (noise == PointNoise::kGaussian) {
        uv += sigma_px * Eigen::Vector2d(gauss(rng), gauss(rng));
      } else {
        uv += sigma_px * Eigen::Vector2d(uniform(rng), uniform(rng));
      }
      v.world.push_back(p);
      v.image.push_back(uv);
    }
    problem.views.push_back(std::move(v));
  }
  return problem;
}

std::vector<calib::PanTilt> PaperAngles(double pan0_deg, double tilt0_deg, double motion_deg,
                                        double step_deg) {
  auto steps = [&](double deg) { return calib::DegToRad(std::round(deg / step_deg) * step_deg); };
  const double p0 = steps(pan0_deg), t0 = steps(tilt0_deg), m = steps(motion_deg);
  return {{p0, t0}, {p0, t0 + m}, {p0 + m, t0 + m}};
}

std::vector<Rigid> PaperSequence(double pan0_deg, double tilt0_deg, double motion_deg,
                                 double step_deg) {
  std::vector<Rigid> poses;
  for (const auto& a : PaperAngles(pan0_deg, tilt0_deg, motion_deg, step_deg)) {
    poses.push_back(calib::BaseFromRobot(a.pan_rad, a.tilt_rad));
  }
  return poses;
}

namespace {

// Reflectance of the chart plane at (x, y) in the world frame, and an id of
// the uniform region it lies in (equal ids: the same convex region).
struct Chessboard {
  int cols, rows, margin;
  double s;
  double black, white, background;

  [[nodiscard]] long Region(double x, double y) const {
    const double a = std::floor(x / s), b = std::floor(y / s);
    if (a < -1 - margin || a > cols - 1 + margin || b < -1 - margin || b > rows - 1 + margin) {
      return -1;  // background
    }
    if (a < -1 || a > cols - 1 || b < -1 || b > rows - 1) return -2;  // white margin
    return static_cast<long>((a + 1) * (rows + 2) + (b + 1));
  }
  [[nodiscard]] double Value(double x, double y) const {
    const double a = std::floor(x / s), b = std::floor(y / s);
    const long r = Region(x, y);
    if (r == -1) return background;
    if (r == -2) return white;
    // Square (-1, -1), diagonally outside inner corner (0, 0), is black.
    return (static_cast<long>(a + b) % 2 == 0) ? black : white;
  }
};

}  // namespace

namespace {

// A points chart: each point a dark disc of dot_radius_m on a white chart,
// drawn as the circle it projects to (supersampled).
void RenderDots(const Scene& scene, const Rigid& camera_from_world, const RenderOptions& o,
                cv::Mat* out) {
  out->create(scene.image_size.height, scene.image_size.width, CV_32F);
  out->setTo(o.white);
  const int n = std::max(1, o.supersampling);
  for (const auto& p : scene.chart.points) {
    const Eigen::Vector3d pc = camera_from_world * p;
    if (pc.z() <= 0) continue;
    const Eigen::Vector2d c = calib::Project(scene.intrinsics, pc);
    const double r = scene.intrinsics.ku * o.dot_radius_m / pc.z();
    const int x0 = std::max(0, static_cast<int>(std::floor(c.x() - r - 1)));
    const int x1 = std::min(out->cols - 1, static_cast<int>(std::ceil(c.x() + r + 1)));
    const int y0 = std::max(0, static_cast<int>(std::floor(c.y() - r - 1)));
    const int y1 = std::min(out->rows - 1, static_cast<int>(std::ceil(c.y() + r + 1)));
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) {
        int inside = 0;
        for (int b = 0; b < n; ++b) {
          for (int a = 0; a < n; ++a) {
            const Eigen::Vector2d f = RooksSample(a, b, n);
            const double sx = x - 0.5 + f.x() - c.x();
            const double sy = y - 0.5 + f.y() - c.y();
            inside += sx * sx + sy * sy <= r * r ? 1 : 0;
          }
        }
        float& v = out->at<float>(y, x);
        v = std::min(v, static_cast<float>(o.white - (o.white - o.black) * inside / (n * n)));
      }
    }
  }
}

// The chessboard as one camera sees it: for each pixel, its mean
// reflectance over the pixel's area.
class BoardView {
 public:
  BoardView(const Scene& scene, const Rigid& camera_from_world, const RenderOptions& o)
      : board_{scene.chart.cols, scene.chart.rows, o.margin_squares, scene.chart.square_size_m,
               o.black,          o.white,          o.background},
        k_(scene.intrinsics),
        o_(o),
        distorted_(scene.intrinsics.distortion != std::array<double, 5>{}),
        corners_per_row_(scene.image_size.width + 1),
        samples_(std::max(1, o.supersampling)) {
    // Normalised camera coordinates to chart-plane coordinates: the inverse
    // of [r1 r2 t], the plane z = 0 seen by the camera.
    Eigen::Matrix3d H;
    H.col(0) = camera_from_world.R.col(0);
    H.col(1) = camera_from_world.R.col(1);
    H.col(2) = camera_from_world.t;
    G_ = H.inverse();
  }

  // Pixel corners of a row (pixel (i, j) spans i +- 0.5): normalised
  // coordinates, chart-plane coordinates and region (-1: off the plane).
  struct Corners {
    std::vector<double> nx, ny, qx, qy;
    std::vector<long> region;
  };

  // The corners above pixel row j (j - 0.5).
  void Fill(int j, Corners* c) const {
    const auto size = static_cast<size_t>(corners_per_row_);
    c->nx.resize(size);
    c->ny.resize(size);
    c->qx.resize(size);
    c->qy.resize(size);
    c->region.resize(size);
    const double v = j - 0.5;
    for (int i = 0; i < corners_per_row_; ++i) {
      const auto s = static_cast<size_t>(i);
      if (distorted_) {
        const Eigen::Vector2d n = calib::Unproject(k_, {i - 0.5, v});
        c->nx[s] = n.x();
        c->ny[s] = n.y();
      } else {  // the affine inverse of equation (1), with skew
        c->ny[s] = (v - k_.v0) / k_.kv;
        c->nx[s] = (i - 0.5 - k_.u0 - k_.skew * c->ny[s]) / k_.ku;
      }
      c->region[s] = ToPlane(c->nx[s], c->ny[s], &c->qx[s], &c->qy[s])
                         ? board_.Region(c->qx[s], c->qy[s])
                         : -1;
    }
  }

  // Pixel i of the row between corner rows `top` and `bottom`: one region's
  // value where its four corners share a convex region, the background
  // where all four are off the plane, else the mean of its samples.
  [[nodiscard]] double Pixel(const Corners& top, const Corners& bottom, int i) const {
    const auto c0 = static_cast<size_t>(i), c1 = c0 + 1;
    const long r = top.region[c0];
    if (r == top.region[c1] && r == bottom.region[c0] && r == bottom.region[c1] && r != -1) {
      return board_.Value(top.qx[c0], top.qy[c0]);
    }
    if (r == -1 && top.region[c1] == -1 && bottom.region[c0] == -1 && bottom.region[c1] == -1 &&
        !distorted_) {
      return o_.background;
    }
    const int n = samples_;
    double sum = 0;
    for (int b = 0; b < n; ++b) {
      for (int a = 0; a < n; ++a) {
        const Eigen::Vector2d f = RooksSample(a, b, n);
        const double fx = f.x(), fy = f.y();
        const double x = (1 - fy) * ((1 - fx) * top.nx[c0] + fx * top.nx[c1]) +
                         fy * ((1 - fx) * bottom.nx[c0] + fx * bottom.nx[c1]);
        const double y = (1 - fy) * ((1 - fx) * top.ny[c0] + fx * top.ny[c1]) +
                         fy * ((1 - fx) * bottom.ny[c0] + fx * bottom.ny[c1]);
        double px, py;
        sum += ToPlane(x, y, &px, &py) ? board_.Value(px, py) : o_.background;
      }
    }
    return sum / (n * n);
  }

 private:
  bool ToPlane(double x, double y, double* px, double* py) const {
    const double X = G_(0, 0) * x + G_(0, 1) * y + G_(0, 2);
    const double Y = G_(1, 0) * x + G_(1, 1) * y + G_(1, 2);
    const double Z = G_(2, 0) * x + G_(2, 1) * y + G_(2, 2);
    if (Z <= 0) return false;  // behind the camera
    *px = X / Z;
    *py = Y / Z;
    return true;
  }

  const Chessboard board_;
  const calib::Intrinsics& k_;
  const RenderOptions& o_;
  const bool distorted_;
  const int corners_per_row_;
  const int samples_;
  Eigen::Matrix3d G_;
};

}  // namespace

Status RenderReflectance(const Scene& scene, const Rigid& camera_from_world, const RenderOptions& o,
                         cv::Mat* out) {
  if (scene.chart.type == calib::Chart::Type::kPoints) {
    RenderDots(scene, camera_from_world, o, out);
    return {};
  }
  const int w = scene.image_size.width, h = scene.image_size.height;
  const BoardView view(scene, camera_from_world, o);
  out->create(h, w, CV_32F);
  cv::Mat& img = *out;
  // Bands of rows in parallel; each carries its own two rows of corners.
  cv::parallel_for_(cv::Range(0, h), [&](const cv::Range& rows) {
    BoardView::Corners top, bottom;
    view.Fill(rows.start, &top);
    for (int j = rows.start; j < rows.end; ++j) {
      view.Fill(j + 1, &bottom);
      float* row = img.ptr<float>(j);
      for (int i = 0; i < w; ++i) row[i] = static_cast<float>(view.Pixel(top, bottom, i));
      std::swap(top, bottom);
    }
  });
  return {};
}

Result<cv::Mat> Expose(const cv::Mat& reflectance, const RenderOptions& o, RenderBuffers* buffers) {
  if (o.bit_depth != 8 && o.bit_depth != 16) {
    return MakeError(ErrorCode::kInvalidArgument, "bit_depth must be 8 or 16");
  }
  RenderBuffers local;
  RenderBuffers& b = buffers != nullptr ? *buffers : local;
  if (o.blur_sigma_px > 0) {
    cv::GaussianBlur(reflectance, b.sensor, cv::Size(), o.blur_sigma_px);
  } else {
    reflectance.copyTo(b.sensor);
  }
  if (o.noise_sigma > 0) {
    b.noise.create(b.sensor.size(), CV_32F);
    cv::RNG rng(o.seed);
    rng.fill(b.noise, cv::RNG::NORMAL, 0.0, o.noise_sigma);
    b.sensor += b.noise;
  }
  cv::Mat out;
  const double full = o.bit_depth == 8 ? 255.0 : 65535.0;
  b.sensor.convertTo(out, o.bit_depth == 8 ? CV_8U : CV_16U, full);
  return out;
}

Result<cv::Mat> Render(const Scene& scene, const Rigid& camera_from_world, const RenderOptions& o,
                       RenderBuffers* buffers) {
  if (o.bit_depth != 8 && o.bit_depth != 16) {
    return MakeError(ErrorCode::kInvalidArgument, "bit_depth must be 8 or 16");
  }
  RenderBuffers local;
  RenderBuffers& b = buffers != nullptr ? *buffers : local;
  if (auto st = RenderReflectance(scene, camera_from_world, o, &b.reflectance); !st) {
    return st.error();
  }
  return Expose(b.reflectance, o, &b);
}

}  // namespace pthead::sim
