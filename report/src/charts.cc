#include "charts.h"

#include <cairo-svg.h>
#include <cairo.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <memory>

namespace pthead::report {

Colour ViewColour(size_t k) {
  static constexpr Colour kPalette[] = {{0.12, 0.47, 0.71}, {1.00, 0.50, 0.05}, {0.17, 0.63, 0.17},
                                        {0.84, 0.15, 0.16}, {0.58, 0.40, 0.74}, {0.55, 0.34, 0.29},
                                        {0.89, 0.47, 0.76}, {0.50, 0.50, 0.50}, {0.74, 0.74, 0.13},
                                        {0.09, 0.75, 0.81}};
  return kPalette[k % (sizeof kPalette / sizeof kPalette[0])];
}

namespace {

// An SVG drawing into a string.
class Svg {
 public:
  Svg(double width, double height)
      : surface_(cairo_svg_surface_create_for_stream(&Svg::Append, &text_, width, height),
                 &cairo_surface_destroy),
        cr_(cairo_create(surface_.get()), &cairo_destroy) {
    cairo_select_font_face(cr_.get(), "sans-serif", CAIRO_FONT_SLANT_NORMAL,
                           CAIRO_FONT_WEIGHT_NORMAL);
    cairo_set_font_size(cr_.get(), 12);
    cairo_set_source_rgb(cr_.get(), 1, 1, 1);
    cairo_paint(cr_.get());
  }
  cairo_t* cr() { return cr_.get(); }
  std::string Finish() {
    cr_.reset();
    cairo_surface_finish(surface_.get());
    surface_.reset();
    return text_;
  }
  // Text with its left (align 0), centre (0.5) or right (1) at x.
  void Text(double x, double y, const std::string& text, double align = 0) {
    cairo_text_extents_t e;
    cairo_text_extents(cr(), text.c_str(), &e);
    cairo_move_to(cr(), x - align * e.x_advance, y);
    cairo_show_text(cr(), text.c_str());
  }

 private:
  static cairo_status_t Append(void* closure, const unsigned char* data, unsigned int length) {
    static_cast<std::string*>(closure)->append(reinterpret_cast<const char*>(data), length);
    return CAIRO_STATUS_SUCCESS;
  }
  std::string text_;  // before the surface: it writes into it until destroyed
  std::unique_ptr<cairo_surface_t, decltype(&cairo_surface_destroy)> surface_;
  std::unique_ptr<cairo_t, decltype(&cairo_destroy)> cr_;
};

// The smallest of 1, 2 and 5 times a power of ten at least `x`.
double NiceCeil(double x) {
  if (!(x > 0)) return 1;
  const double p = std::pow(10.0, std::floor(std::log10(x)));
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    if (m * p >= x * (1 - 1e-12)) return m * p;
  }
  return 10 * p;
}

std::string Format(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%.3g", v);
  return text;
}

}  // namespace

std::string ResidualScatterSvg(const Report& report) {
  constexpr double kSize = 440, kMargin = 56, kPlot = kSize - 2 * kMargin;
  double largest = 0;
  for (const ReportView& v : report.views) {
    for (size_t j = 0; j < v.measured.size() && j < v.predicted.size(); ++j) {
      largest = std::max(largest, (v.measured[j] - v.predicted[j]).cwiseAbs().maxCoeff());
    }
  }
  const double range = NiceCeil(largest);
  Svg svg(kSize + 120, kSize);
  cairo_t* cr = svg.cr();
  const double cx = kMargin + kPlot / 2, cy = kMargin + kPlot / 2, scale = kPlot / (2 * range);
  // The frame, the axes through zero and the ticks.
  cairo_set_line_width(cr, 1);
  cairo_set_source_rgb(cr, 0.8, 0.8, 0.8);
  for (int i = -2; i <= 2; ++i) {
    const double d = i * kPlot / 4;
    cairo_move_to(cr, cx + d, kMargin);
    cairo_line_to(cr, cx + d, kMargin + kPlot);
    cairo_move_to(cr, kMargin, cy + d);
    cairo_line_to(cr, kMargin + kPlot, cy + d);
  }
  cairo_stroke(cr);
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_rectangle(cr, kMargin, kMargin, kPlot, kPlot);
  cairo_stroke(cr);
  for (int i = -2; i <= 2; ++i) {
    const std::string label = Format(i * range / 2);
    svg.Text(cx + i * kPlot / 4, kMargin + kPlot + 16, label, 0.5);
    svg.Text(kMargin - 6, cy + i * kPlot / 4 + 4, label, 1);
  }
  svg.Text(cx, kSize - 12, "u residual, measured - predicted (px)", 0.5);
  cairo_save(cr);
  cairo_translate(cr, 14, cy);
  cairo_rotate(cr, -M_PI / 2);
  svg.Text(0, 0, "v residual (px, down)", 0.5);
  cairo_restore(cr);
  // The overall RMS.
  const double dashes[] = {4, 3};
  cairo_set_dash(cr, dashes, 2, 0);
  cairo_new_sub_path(cr);
  cairo_arc(cr, cx, cy, std::min(report.rms_px * scale, kPlot / 2), 0, 2 * M_PI);
  cairo_stroke(cr);
  cairo_set_dash(cr, nullptr, 0, 0);
  // The residuals.
  for (size_t k = 0; k < report.views.size(); ++k) {
    const ReportView& v = report.views[k];
    const Colour c = ViewColour(k);
    cairo_set_source_rgba(cr, c.r, c.g, c.b, 0.75);
    for (size_t j = 0; j < v.measured.size() && j < v.predicted.size(); ++j) {
      const Eigen::Vector2d r = v.measured[j] - v.predicted[j];
      cairo_new_sub_path(cr);
      cairo_arc(cr, cx + r.x() * scale, cy + r.y() * scale, 2.5, 0, 2 * M_PI);
      cairo_fill(cr);
    }
    cairo_rectangle(cr, kSize - 20, kMargin + 18.0 * static_cast<double>(k), 10, 10);
    cairo_fill(cr);
    cairo_set_source_rgb(cr, 0, 0, 0);
    svg.Text(kSize - 4, kMargin + 18.0 * static_cast<double>(k) + 10, "view " + std::to_string(k));
  }
  cairo_set_source_rgb(cr, 0, 0, 0);
  svg.Text(kSize - 20, kMargin + 18.0 * static_cast<double>(report.views.size()) + 14,
           "- - RMS " + Format(report.rms_px) + " px");
  return svg.Finish();
}

std::string RmsBarsSvg(const Report& report) {
  // As tall and at least as wide as the scatter beside it, so that the
  // page shows both at one scale, their plots level.
  constexpr double kHeight = 440, kTop = 56, kBottom = 56, kLeft = 60, kBar = 44, kGap = 20;
  const double n = static_cast<double>(report.views.size());
  const double width = std::max(560.0, kLeft + n * (kBar + kGap) + 150);
  double top = report.rms_px;
  for (const ReportView& v : report.views) {
    top = std::max({top, v.rms_px, v.expected_rms_px.value_or(0.0)});
  }
  top = NiceCeil(1.1 * top);
  const double plot = kHeight - kTop - kBottom;
  auto y_of = [&](double v) { return kTop + plot * (1 - v / top); };
  Svg svg(width, kHeight);
  cairo_t* cr = svg.cr();
  cairo_set_line_width(cr, 1);
  for (int i = 0; i <= 4; ++i) {
    const double v = top * i / 4;
    cairo_set_source_rgb(cr, 0.85, 0.85, 0.85);
    cairo_move_to(cr, kLeft, y_of(v));
    cairo_line_to(cr, kLeft + n * (kBar + kGap), y_of(v));
    cairo_stroke(cr);
    cairo_set_source_rgb(cr, 0, 0, 0);
    svg.Text(kLeft - 6, y_of(v) + 4, Format(v), 1);
  }
  cairo_save(cr);
  cairo_translate(cr, 14, kTop + plot / 2);
  cairo_rotate(cr, -M_PI / 2);
  svg.Text(0, 0, "RMS (px)", 0.5);
  cairo_restore(cr);
  bool expected = false;
  for (size_t k = 0; k < report.views.size(); ++k) {
    const ReportView& v = report.views[k];
    const double x = kLeft + kGap / 2 + static_cast<double>(k) * (kBar + kGap);
    const Colour c = ViewColour(k);
    cairo_set_source_rgb(cr, c.r, c.g, c.b);
    cairo_rectangle(cr, x, y_of(v.rms_px), kBar, y_of(0) - y_of(v.rms_px));
    cairo_fill(cr);
    cairo_set_source_rgb(cr, 0, 0, 0);
    // The value above the bar and above its expected mark, never under it.
    const double label_y = std::min(y_of(v.rms_px), y_of(v.expected_rms_px.value_or(0.0)));
    svg.Text(x + kBar / 2, label_y - 6, Format(v.rms_px), 0.5);
    svg.Text(x + kBar / 2, y_of(0) + 16, "view " + std::to_string(k), 0.5);
    if (v.expected_rms_px) {
      expected = true;
      cairo_set_line_width(cr, 3);
      cairo_move_to(cr, x - 4, y_of(*v.expected_rms_px));
      cairo_line_to(cr, x + kBar + 4, y_of(*v.expected_rms_px));
      cairo_stroke(cr);
      cairo_set_line_width(cr, 1);
    }
  }
  const double dashes[] = {5, 3};
  cairo_set_dash(cr, dashes, 2, 0);
  cairo_move_to(cr, kLeft, y_of(report.rms_px));
  cairo_line_to(cr, kLeft + n * (kBar + kGap), y_of(report.rms_px));
  cairo_stroke(cr);
  cairo_set_dash(cr, nullptr, 0, 0);
  const double legend = kLeft + n * (kBar + kGap) + 10;
  svg.Text(legend, y_of(report.rms_px) + 4, "all: " + Format(report.rms_px) + " px");
  if (expected) svg.Text(legend, kTop + 10, "bar mark: expected");
  svg.Text(kLeft, kHeight - 12, "each view's RMS, measured - predicted");
  return svg.Finish();
}

namespace {

// A colour for t in [0, 1]: dark blue, through teal and green, to yellow
// (a perceptually ordered ramp, readable in grey too).
Colour Ramp(double t) {
  static constexpr Colour kStops[] = {{0.27, 0.00, 0.33},
                                      {0.23, 0.32, 0.55},
                                      {0.13, 0.57, 0.55},
                                      {0.37, 0.79, 0.38},
                                      {0.99, 0.91, 0.14}};
  t = std::clamp(t, 0.0, 1.0) * 4;
  const auto i = static_cast<size_t>(std::min(3.0, std::floor(t)));
  const double f = t - static_cast<double>(i);
  const Colour& a = kStops[i];
  const Colour& b = kStops[i + 1];
  return {a.r + f * (b.r - a.r), a.g + f * (b.g - a.g), a.b + f * (b.b - a.b)};
}

}  // namespace

namespace {

// A colour map of `map` (its cells over a plot `aspect` high for 1 wide),
// with dots at `dots` (0..1 across, 0..1 down), a title and a colour scale
// in `unit`; the plot's ends labelled with `x_ends` and `y_ends` if given.
std::string ColourMapSvg(const calib::UncertaintyMap& map, double aspect, const std::string& title,
                         const std::string& unit, const std::vector<Eigen::Vector2d>& dots,
                         const std::array<std::string, 2>& x_ends,
                         const std::array<std::string, 2>& y_ends) {
  constexpr double kWidth = 480, kMargin = 56, kScaleWidth = 120;
  const double plot_h = kWidth * aspect;
  Svg svg(kMargin + kWidth + kScaleWidth, 2 * kMargin + plot_h);
  cairo_t* cr = svg.cr();
  // The scale from 0: a map that hardly varies shows as one colour, not
  // as its noise stretched over the whole ramp.
  const double lo = 0;
  const double hi = std::max(*std::max_element(map.sigma.begin(), map.sigma.end()), 1e-12);
  const double cell_w = kWidth / map.cols, cell_h = plot_h / map.rows;
  for (int r = 0; r < map.rows; ++r) {
    for (int c = 0; c < map.cols; ++c) {
      const double v = map.sigma[static_cast<size_t>(r * map.cols + c)];
      const Colour col = Ramp((v - lo) / (hi - lo));
      cairo_set_source_rgb(cr, col.r, col.g, col.b);
      cairo_rectangle(cr, kMargin + c * cell_w, kMargin + r * cell_h, cell_w + 0.5, cell_h + 0.5);
      cairo_fill(cr);
    }
  }
  // White dots ringed in black: seen on either end of the ramp.
  for (const Eigen::Vector2d& p : dots) {
    cairo_new_sub_path(cr);
    cairo_arc(cr, kMargin + p.x() * kWidth, kMargin + p.y() * plot_h, 2.2, 0, 2 * M_PI);
  }
  cairo_set_source_rgb(cr, 1, 1, 1);
  cairo_fill_preserve(cr);
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_set_line_width(cr, 0.6);
  cairo_stroke(cr);
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_set_line_width(cr, 1);
  cairo_rectangle(cr, kMargin, kMargin, kWidth, plot_h);
  cairo_stroke(cr);
  svg.Text(kMargin, kMargin - 12, title);
  if (!x_ends[0].empty()) {
    svg.Text(kMargin, kMargin + plot_h + 16, x_ends[0]);
    svg.Text(kMargin + kWidth, kMargin + plot_h + 16, x_ends[1], 1);
    svg.Text(kMargin - 4, kMargin + 10, y_ends[0], 1);
    svg.Text(kMargin - 4, kMargin + plot_h, y_ends[1], 1);
  }
  const double x0 = kMargin + kWidth + 20;
  for (int i = 0; i < 64; ++i) {
    const Colour col = Ramp(1.0 - i / 63.0);
    cairo_set_source_rgb(cr, col.r, col.g, col.b);
    cairo_rectangle(cr, x0, kMargin + i * plot_h / 64, 18, plot_h / 64 + 0.5);
    cairo_fill(cr);
  }
  cairo_set_source_rgb(cr, 0, 0, 0);
  svg.Text(x0 + 24, kMargin + 10, Format(hi) + " " + unit);
  svg.Text(x0 + 24, kMargin + plot_h, Format(lo) + " " + unit);
  return svg.Finish();
}

}  // namespace

std::string UncertaintyMapSvg(const Report& report) {
  if (!report.uncertainty || report.uncertainty->sigma.empty()) return "";
  std::vector<Eigen::Vector2d> dots;
  for (const ReportView& v : report.views) {
    for (const Eigen::Vector2d& p : v.measured) {
      dots.emplace_back(p.x() / report.image_size.width, p.y() / report.image_size.height);
    }
  }
  return ColourMapSvg(*report.uncertainty,
                      static_cast<double>(report.image_size.height) / report.image_size.width,
                      "projection sigma at " + Format(report.uncertainty->range_m) +
                          " m (px); white: the views' corners",
                      "px", dots, {"", ""}, {"", ""});
}

std::string PointingMapSvg(const Report& report) {
  if (!report.pointing || report.pointing->map.sigma.empty()) return "";
  const PointingMap& p = *report.pointing;
  std::vector<Eigen::Vector2d> dots;
  for (const Eigen::Vector2d& v : p.views_deg) {
    dots.emplace_back((v.x() - p.pan_deg[0]) / (p.pan_deg[1] - p.pan_deg[0]),
                      (p.tilt_deg[1] - v.y()) / (p.tilt_deg[1] - p.tilt_deg[0]));
  }
  return ColourMapSvg(
      p.map, 0.6,
      "pointing sigma at " + Format(p.map.range_m) + " m (deg) over pan and tilt; white: the views",
      "deg", dots, {"pan " + Format(p.pan_deg[0]), Format(p.pan_deg[1]) + " deg"},
      {"tilt " + Format(p.tilt_deg[1]), Format(p.tilt_deg[0])});
}

}  // namespace pthead::report
