#include "pthead/calib/detect.h"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <sstream>

namespace pthead::calib {
namespace {

// Mean grey level in a small disc around a point.
double MeanAround(const cv::Mat& grey, const Eigen::Vector2d& c, double radius) {
  const int r = std::max(1, static_cast<int>(radius));
  double sum = 0;
  int n = 0;
  for (int dy = -r; dy <= r; ++dy) {
    for (int dx = -r; dx <= r; ++dx) {
      const int x = static_cast<int>(std::lround(c.x())) + dx;
      const int y = static_cast<int>(std::lround(c.y())) + dy;
      if (dx * dx + dy * dy > r * r || x < 0 || y < 0 || x >= grey.cols || y >= grey.rows) {
        continue;
      }
      sum += grey.at<uint8_t>(y, x);
      ++n;
    }
  }
  return n > 0 ? sum / n : 0.0;
}

constexpr double kMinSharpness = 0.06;
// How far a tracked corner may have moved since the frame before (px): a
// ringing head's frame-to-frame shift is a pixel or so.
constexpr double kTrackReachPx = 3.0;
// The grid is placed on a copy of at most this many pixels: OpenCV's
// detectors take time and memory that grow fast with the image (on
// 6000x6000 pixels of noise, 51 s and 7.2 GB), and a chart big enough to
// fill a larger image is placed as well on the copy. The corners are then
// refined on the full image.
constexpr double kPlacePixels = 2.2e6;
// Grey levels of spread (the standard deviation, 8-bit) below which an
// image is flat: a chart in view spreads over tens of levels, the sensor
// noise of a flat image over one or two.
constexpr double kMinContrast = 4;

// Steepest edges relative to the contrast: about 0.4 for a sharp image,
// falling as 1 / blur radius.
double Sharpness(const cv::Mat& grey) {
  if (grey.empty()) return 0;
  cv::Mat gx, gy, mag;
  cv::Sobel(grey, gx, CV_32F, 1, 0, 3, 1.0 / 8);
  cv::Sobel(grey, gy, CV_32F, 0, 1, 3, 1.0 / 8);
  cv::magnitude(gx, gy, mag);  // continuous, freshly allocated
  auto* m = mag.ptr<float>();
  const size_t n = mag.total();
  std::nth_element(m, m + static_cast<std::ptrdiff_t>(0.999 * static_cast<double>(n - 1)), m + n);
  const double steepest = m[static_cast<size_t>(0.999 * static_cast<double>(n - 1))];
  // Contrast: the 1st to the 99th percentile of grey, from a histogram.
  std::array<size_t, 256> hist{};
  for (int r = 0; r < grey.rows; ++r) {
    const uint8_t* row = grey.ptr<uint8_t>(r);
    for (int c = 0; c < grey.cols; ++c) ++hist[row[c]];
  }
  auto percentile = [&](double q) {
    const auto target = static_cast<size_t>(q * static_cast<double>(n));
    size_t seen = 0;
    for (size_t v = 0; v < hist.size(); ++v) {
      seen += hist[v];
      if (seen > target) return static_cast<double>(v);
    }
    return 255.0;
  };
  const double contrast = percentile(0.99) - percentile(0.01);
  return contrast > 0 ? steepest / contrast : 0.0;
}

// The saddle point of the smoothed image near `c`: a chessboard corner is
// centrally symmetric, so after a symmetric blur it is a critical point of
// the intensity. Fits I = a + bx + cy + dx^2 + exy + fy^2 on a 9x9 window,
// each pixel weighed by a Gaussian of kSaddleWeightPx centred on the
// estimate (not on the nearest pixel), until it settles. Samples symmetric
// about the corner leave the even intensity no gradient term, however
// poorly a quadratic fits it; a window centred on the nearest pixel is
// asymmetric by the sub-pixel phase, and the misfit shifted its saddle by
// 0.009 to 0.010 px RMS per axis on noise-free renders, the same at every
// frame of a pose (0.003 to 0.006 with the weights: TheRepeatableErrorIsSmall
// in detect_test). OpenCV's refinements lock to pixels by about 0.05 px.
constexpr int kSaddleHalf = 4;
constexpr double kSaddleWeightPx = 1.2;
std::optional<Eigen::Vector2d> RefineSaddle(const cv::Mat& smooth, Eigen::Vector2d c) {
  for (int it = 0; it < 20; ++it) {
    const int cx = static_cast<int>(std::lround(c.x())), cy = static_cast<int>(std::lround(c.y()));
    if (cx - kSaddleHalf < 0 || cy - kSaddleHalf < 0 || cx + kSaddleHalf >= smooth.cols ||
        cy + kSaddleHalf >= smooth.rows) {
      return std::nullopt;
    }
    // The weighted normal equations, in coordinates about the estimate;
    // the Gaussian's weights are a column's times a row's.
    constexpr int kSide = 2 * kSaddleHalf + 1;
    constexpr double k = -0.5 / (kSaddleWeightPx * kSaddleWeightPx);
    const auto offsets =
        Eigen::Array<double, kSide, 1>::LinSpaced(kSide, -kSaddleHalf, kSaddleHalf);
    const Eigen::Array<double, kSide, 1> x = offsets + (cx - c.x()), y = offsets + (cy - c.y());
    const Eigen::Array<double, kSide, 1> wx = (k * x.square()).exp(), wy = (k * y.square()).exp();
    Eigen::Matrix<double, 6, 6> AtA = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> Atb = Eigen::Matrix<double, 6, 1>::Zero();
    for (int j = 0; j < kSide; ++j) {
      const float* row = smooth.ptr<float>(cy - kSaddleHalf + j) + (cx - kSaddleHalf);
      for (int i = 0; i < kSide; ++i) {
        Eigen::Matrix<double, 6, 1> a;
        a << 1, x[i], y[j], x[i] * x[i], x[i] * y[j], y[j] * y[j];
        const double w = wx[i] * wy[j];
        AtA.selfadjointView<Eigen::Lower>().rankUpdate(a, w);
        Atb += w * row[i] * a;
      }
    }
    const Eigen::Matrix<double, 6, 1> p = AtA.selfadjointView<Eigen::Lower>().ldlt().solve(Atb);
    Eigen::Matrix2d H;
    H << 2 * p(3), p(4), p(4), 2 * p(5);
    if (H.determinant() >= 0) return std::nullopt;  // not a saddle
    const Eigen::Vector2d next = c - H.inverse() * Eigen::Vector2d(p(1), p(2));
    const bool settled = (next - c).norm() < 1e-5;
    c = next;
    if (settled) return c;
  }
  return c;
}

// The number of dark convex quadrilaterals of about the same size (within a
// factor of 3 of their median area), counted at half resolution: the black
// squares of a chessboard in view. OpenCV's classic detector takes tens of
// seconds to fail when the board's size differs from the pattern asked for;
// this count tells in milliseconds whether the sizes can match.
int CountDarkSquares(const cv::Mat& grey) {
  cv::Mat half, mask;
  cv::resize(grey, half, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
  cv::threshold(half, mask, 0, 255, cv::THRESH_BINARY_INV | cv::THRESH_OTSU);
  cv::erode(mask, mask, cv::Mat());  // separates squares that touch at corners
  std::vector<std::vector<cv::Point>> contours;
  cv::findContours(mask, contours, cv::RETR_LIST, cv::CHAIN_APPROX_SIMPLE);
  std::vector<double> areas;
  std::vector<cv::Point> poly;
  for (const auto& c : contours) {
    if (c.size() < 4) continue;
    cv::approxPolyDP(c, poly, 0.08 * cv::arcLength(c, true), true);
    const double area = poly.size() == 4 && cv::isContourConvex(poly) ? cv::contourArea(poly) : 0;
    if (area >= 9) areas.push_back(area);
  }
  if (areas.empty()) return 0;
  std::vector<double> sorted = areas;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2),
                   sorted.end());
  const double median = sorted[sorted.size() / 2];
  return static_cast<int>(std::count_if(
      areas.begin(), areas.end(), [&](double a) { return a > median / 3 && a < median * 3; }));
}

Error TooBlurred(double sharpness) {
  std::ostringstream why;
  why << "the image is too blurred for accurate corners (edge sharpness " << sharpness
      << ", at least " << kMinSharpness << " needed; a sharp image has about 0.4): refocus, "
      << "or wait for the head to settle";
  return MakeError(ErrorCode::kChartNotFound, why.str());
}

// Smooths a patch around one corner (never the whole image) and finds its
// saddle point there.
std::optional<Eigen::Vector2d> RefineCorner(const cv::Mat& source, const Eigen::Vector2d& c,
                                            double sigma) {
  const int reach = kSaddleHalf + 3;  // the fit's window plus how far it may move
  const int r = reach + static_cast<int>(std::ceil(3 * sigma)) + 1;
  const int cx = static_cast<int>(std::lround(c.x())), cy = static_cast<int>(std::lround(c.y()));
  if (cx - r < 0 || cy - r < 0 || cx + r >= source.cols || cy + r >= source.rows) {
    return std::nullopt;
  }
  cv::Mat patch;
  source(cv::Rect(cx - r, cy - r, 2 * r + 1, 2 * r + 1)).convertTo(patch, CV_32F);
  cv::GaussianBlur(patch, patch, cv::Size(), sigma);
  const Eigen::Vector2d offset(cx - r, cy - r);
  // Only the inner part, unaffected by the patch's border, may be used.
  const cv::Mat inner = patch(cv::Rect(r - reach, r - reach, 2 * reach + 1, 2 * reach + 1));
  const Eigen::Vector2d inner_offset = offset + Eigen::Vector2d(r - reach, r - reach);
  auto s = RefineSaddle(inner, c - inner_offset);
  if (!s) return std::nullopt;
  return *s + inner_offset;
}

// Sub-pixel refinement of a chessboard's corners in place: smooth over up
// to 3 px, a fraction of a square, on the full depth of a 16-bit grey
// image, else on the 8-bit grey. A corner whose saddle point is not found
// within `reach` px stays as it was. Returns how many were refined.
size_t RefineCorners(const cv::Mat& image, const cv::Mat& grey, int cols, int rows, double reach,
                     std::vector<Eigen::Vector2d>* corners) {
  std::vector<Eigen::Vector2d>& c = *corners;
  double square_px = std::numeric_limits<double>::infinity();
  for (int j = 0; j < rows; ++j) {
    for (int i = 0; i + 1 < cols; ++i) {
      square_px = std::min(
          square_px,
          (c[static_cast<size_t>(j * cols + i + 1)] - c[static_cast<size_t>(j * cols + i)]).norm());
    }
  }
  const cv::Mat& source = image.depth() == CV_16U && image.channels() == 1 ? image : grey;
  const double sigma = std::clamp(square_px / 8.0, 0.8, 3.0);
  size_t refined_count = 0;
  for (auto& corner : c) {
    const auto refined = RefineCorner(source, corner, sigma);
    if (refined && (*refined - corner).norm() < reach) {
      corner = *refined;
      ++refined_count;
    }
  }
  return refined_count;
}

}  // namespace

cv::Mat ToGrey8(const cv::Mat& image) {
  cv::Mat grey = image;
  if (image.channels() == 3) cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  if (image.channels() == 4) cv::cvtColor(image, grey, cv::COLOR_BGRA2GRAY);
  if (grey.depth() == CV_8U) return grey;
  cv::Mat out;
  double lo = 0, hi = 0;
  cv::minMaxLoc(grey, &lo, &hi);
  const double scale = hi > lo ? 255.0 / (hi - lo) : 1.0;
  grey.convertTo(out, CV_8U, scale, -lo * scale);
  return out;
}

namespace {

// The grey image where the grid is placed: at most kPlacePixels (scaled by
// *scale), refused where it is nearly uniform. A flat image (a lens cap, a
// dark room, a wall) holds no chart: say so, rather than blame focus on
// edges that are not there.
Result<cv::Mat> PlacementImage(const cv::Mat& grey, double* scale) {
  cv::Mat place = grey;
  *scale = 1.0;
  if (static_cast<double>(grey.total()) > kPlacePixels) {
    *scale = std::sqrt(kPlacePixels / static_cast<double>(grey.total()));
    cv::resize(grey, place, cv::Size(), *scale, *scale, cv::INTER_AREA);
  }
  cv::Scalar mean, spread;
  cv::meanStdDev(place, mean, spread);
  if (spread[0] < kMinContrast) {
    std::ostringstream why;
    why.precision(2);
    why << "no chart in view: the image is nearly uniform (grey " << std::fixed << mean[0] << " +- "
        << spread[0] << "); check the lens cap, the lighting and that the chart is "
        << "in front of the camera";
    return MakeError(ErrorCode::kChartNotFound, why.str());
  }
  return place;
}

// The grid placed in `place`, in its pixels, in the detector's order; or
// why not (not found, too blurred, around the board or in all). The classic
// detector finds the grid in milliseconds where the board is clean and of
// the asked size; the SB detector, which copes with harder images but takes
// up to a second, is the fallback. Either only places the grid: the corners
// are refined after.
Result<std::vector<cv::Point2f>> PlaceGrid(const cv::Mat& place, int cols, int rows) {
  std::vector<cv::Point2f> found;
  const cv::Size pattern(cols, rows);
  // A board of cols x rows inner corners has (cols+1)(rows+1) squares, half
  // of them black (rounded either way).
  const int black_squares = (cols + 1) * (rows + 1) / 2;
  bool ok = false;
  if (std::abs(CountDarkSquares(place) - black_squares) <= 1) {
    ok = cv::findChessboardCorners(place, pattern, found,
                                   cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE);
  }
  if (!ok || found.size() != static_cast<size_t>(cols * rows)) {
    // (CALIB_CB_EXHAUSTIVE finds little more and takes tens of seconds to
    // say that an image holds no board.)
    ok = cv::findChessboardCornersSB(place, pattern, found,
                                     cv::CALIB_CB_ACCURACY | cv::CALIB_CB_NORMALIZE_IMAGE);
  }
  if (!ok || found.size() != static_cast<size_t>(cols * rows)) {
    if (const double sharpness = Sharpness(place); sharpness < kMinSharpness) {
      return TooBlurred(sharpness);
    }
    std::ostringstream why;
    why << "no " << cols << "x" << rows
        << " chessboard found: check that the whole chart is in the image, evenly lit and "
           "the inner-corner counts are right";
    return MakeError(ErrorCode::kChartNotFound, why.str());
  }
  // Corners in an image this soft are far off even where a detector still
  // finds the grid: judge the sharpness around the board itself.
  const cv::Rect board = cv::boundingRect(found);
  const int margin = std::max(board.width / cols, board.height / rows);
  const cv::Rect roi = (board + cv::Size(2 * margin, 2 * margin) - cv::Point(margin, margin)) &
                       cv::Rect(0, 0, place.cols, place.rows);
  if (const double sharpness = Sharpness(place(roi)); sharpness < kMinSharpness) {
    return TooBlurred(sharpness);
  }
  return found;
}

// The found grid (full-image pixels, i fastest along a row of `cols`) in
// the chart's order (conventions.md): of the board's symmetries that keep
// its shape and do not mirror it, those whose square (0, 0) is black, and
// of them the one whose corner (0, 0) is nearest the image's top-left.
Result<std::vector<Eigen::Vector2d>> OrientGrid(const cv::Mat& grey,
                                                const std::vector<cv::Point2f>& found, int cols,
                                                int rows) {
  auto g = [&](int i, int j) {
    const cv::Point2f& p = found[static_cast<size_t>(j * cols + i)];
    return Eigen::Vector2d(p.x, p.y);
  };
  using Map = std::array<int, 6>;  // i' = a + b*i + c*j, j' = d + e*i + f*j
  std::vector<Map> maps = {{0, 1, 0, 0, 0, 1},
                           {cols - 1, -1, 0, 0, 0, 1},
                           {0, 1, 0, rows - 1, 0, -1},
                           {cols - 1, -1, 0, rows - 1, 0, -1}};
  if (cols == rows) {
    maps.insert(maps.end(), {{0, 0, 1, 0, 1, 0},
                             {cols - 1, 0, -1, 0, 1, 0},
                             {0, 0, 1, rows - 1, -1, 0},
                             {cols - 1, 0, -1, rows - 1, -1, 0}});
  }
  double best_distance = std::numeric_limits<double>::infinity();
  std::vector<Eigen::Vector2d> best;
  for (const Map& m : maps) {
    auto at = [&](int i, int j) {
      return g(m[0] + m[1] * i + m[2] * j, m[3] + m[4] * i + m[5] * j);
    };
    const Eigen::Vector2d x_axis = at(cols - 1, 0) - at(0, 0);
    const Eigen::Vector2d y_axis = at(0, rows - 1) - at(0, 0);
    if (x_axis.x() * y_axis.y() - x_axis.y() * y_axis.x() <= 0) continue;  // mirrored
    const double square = 0.5 * ((at(1, 0) - at(0, 0)).norm() + (at(0, 1) - at(0, 0)).norm());
    const Eigen::Vector2d c00 = 0.25 * (at(0, 0) + at(1, 0) + at(0, 1) + at(1, 1));
    const Eigen::Vector2d c10 = 0.25 * (at(1, 0) + at(2, 0) + at(1, 1) + at(2, 1));
    // Square (0, 0) has the colour of the one diagonally outside corner (0, 0).
    if (MeanAround(grey, c00, 0.25 * square) >= MeanAround(grey, c10, 0.25 * square)) continue;
    const double distance = at(0, 0).norm();
    if (distance < best_distance) {
      best_distance = distance;
      best.clear();
      for (int j = 0; j < rows; ++j) {
        for (int i = 0; i < cols; ++i) best.push_back(at(i, j));
      }
    }
  }
  if (best.empty()) {
    return MakeError(ErrorCode::kChartNotFound,
                     "the chessboard was found but its orientation could not be decided (the "
                     "square colours are unclear)");
  }
  return best;
}

}  // namespace

// Named steps: the image to place the grid in, the grid placed, back to
// full-image pixels, oriented, refined.
Result<std::vector<Eigen::Vector2d>> DetectChessboard(const cv::Mat& image, int cols, int rows) {
  if (cols < 3 || rows < 3) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "a chessboard needs at least 3x3 inner corners to be oriented");
  }
  if (image.empty()) return MakeError(ErrorCode::kInvalidArgument, "the image is empty");
  const cv::Mat grey = ToGrey8(image);
  double scale = 1.0;
  auto place = PlacementImage(grey, &scale);
  if (!place) return place.error();
  auto found = PlaceGrid(*place, cols, rows);
  if (!found) return found.error();
  // Back to full-image pixels (pixel centres at integers in both).
  for (cv::Point2f& p : *found) {
    p = cv::Point2f(static_cast<float>((p.x + 0.5) / scale - 0.5),
                    static_cast<float>((p.y + 0.5) / scale - 0.5));
  }
  auto best = OrientGrid(grey, *found, cols, rows);
  if (!best) return best.error();
  RefineCorners(image, grey, cols, rows, 1.5 / scale, &*best);
  return best;
}

Result<std::vector<Eigen::Vector2d>> TrackChessboard(const cv::Mat& image,
                                                     const std::vector<Eigen::Vector2d>& corners,
                                                     int cols, int rows) {
  if (cols < 2 || rows < 2 || corners.size() != static_cast<size_t>(cols * rows)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "tracking needs the cols x rows corners found before");
  }
  if (image.empty()) return MakeError(ErrorCode::kInvalidArgument, "the image is empty");
  std::vector<Eigen::Vector2d> tracked = corners;
  if (RefineCorners(image, ToGrey8(image), cols, rows, kTrackReachPx, &tracked) != tracked.size()) {
    return MakeError(ErrorCode::kChartNotFound,
                     "the chessboard's corners are no longer where they were");
  }
  return tracked;
}

Result<std::vector<Eigen::Vector2d>> FollowChessboard(const cv::Mat& image,
                                                      const std::vector<Eigen::Vector2d>* previous,
                                                      int cols, int rows) {
  if (previous) {
    auto tracked = TrackChessboard(image, *previous, cols, rows);
    if (tracked) return tracked;
  }
  return DetectChessboard(ToGrey8(image), cols, rows);
}

Result<std::vector<Eigen::Vector2d>> DetectChessboardAveraged(const std::vector<cv::Mat>& frames,
                                                              int cols, int rows) {
  if (frames.empty()) return MakeError(ErrorCode::kInvalidArgument, "there are no frames");
  std::vector<Eigen::Vector2d> sum;
  for (size_t f = 0; f < frames.size(); ++f) {
    auto corners = DetectChessboard(ToGrey8(frames[f]), cols, rows);
    if (!corners) {
      if (frames.size() == 1) return corners.error();
      return corners.error().With("frame " + std::to_string(f + 1) + " of " +
                                  std::to_string(frames.size()));
    }
    if (sum.empty()) {
      sum = *corners;
    } else {
      for (size_t j = 0; j < sum.size(); ++j) sum[j] += (*corners)[j];
    }
  }
  for (Eigen::Vector2d& p : sum) p /= static_cast<double>(frames.size());
  return sum;
}

Result<double> FreshNoisePx(const std::vector<std::vector<Eigen::Vector2d>>& frames) {
  const size_t n = frames.empty() ? 0 : frames[0].size();
  bool same = frames.size() >= 2 && n >= 2;
  for (const auto& f : frames) same = same && f.size() == n;
  if (!same) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "the noise between frames needs the same corners, at least 2, in at least 2 "
                     "frames");
  }
  // Each frame's corners about their own mean, then each corner about its
  // mean over the frames.
  std::vector<std::vector<Eigen::Vector2d>> about(frames.size());
  for (size_t f = 0; f < frames.size(); ++f) {
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    for (const Eigen::Vector2d& p : frames[f]) mean += p;
    mean /= static_cast<double>(n);
    for (const Eigen::Vector2d& p : frames[f]) about[f].push_back(p - mean);
  }
  double sum = 0;
  for (size_t i = 0; i < n; ++i) {
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    for (const auto& f : about) mean += f[i];
    mean /= static_cast<double>(frames.size());
    for (const auto& f : about) sum += (f[i] - mean).squaredNorm();
  }
  // u and v, less a degree of freedom of the frames' and of the corners' each.
  return std::sqrt(sum / (2 * static_cast<double>((frames.size() - 1) * (n - 1))));
}

}  // namespace pthead::calib
