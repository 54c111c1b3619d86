// The report: its files, its numbers, the drawing on its views, and the
// page as a real browser (headless Chromium) shows it.
#include "pthead/report/report.h"
#include "pthead/calib/quality.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "pthead/sim/scenarios.h"
#include "test_support.h"

namespace pthead::report {
namespace {

namespace fs = std::filesystem;

std::string Slurp(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Pixels of `page` within a few levels of the maps' colour ramp (charts.cc:
// dark blue, teal, green, yellow), counted for its lower and upper half.
std::array<int, 2> RampPixels(const cv::Mat& page) {
  static constexpr double kStops[5][3] = {{0.27, 0.00, 0.33},
                                          {0.23, 0.32, 0.55},
                                          {0.13, 0.57, 0.55},
                                          {0.37, 0.79, 0.38},
                                          {0.99, 0.91, 0.14}};
  std::vector<cv::Vec3d> lut;  // RGB, 0..255, t = index / 200
  for (int i = 0; i <= 200; ++i) {
    const double t = 4.0 * i / 200;
    const int k = std::min(3, static_cast<int>(t));
    const double f = t - k;
    cv::Vec3d c;
    for (int j = 0; j < 3; ++j) c[j] = 255 * (kStops[k][j] + f * (kStops[k + 1][j] - kStops[k][j]));
    lut.push_back(c);
  }
  std::array<int, 2> counts{0, 0};
  for (int y = 0; y < page.rows; ++y) {
    for (int x = 0; x < page.cols; ++x) {
      const cv::Vec3b p = page.at<cv::Vec3b>(y, x);
      const cv::Vec3d rgb(p[2], p[1], p[0]);
      if (std::max({rgb[0], rgb[1], rgb[2]}) - std::min({rgb[0], rgb[1], rgb[2]}) < 40) continue;
      for (size_t i = 0; i < lut.size(); ++i) {
        if (cv::norm(rgb - lut[i]) < 6) {
          ++counts[i < 100 ? 0 : 1];
          break;
        }
      }
    }
  }
  return counts;
}

class ReportTest : public pthead::test::TempDirTest {
 protected:
  // A solved paper's sequence with a warning to escape, and its report.
  Report Solved() {
    const sim::Scenario sc = sim::PaperScenario();
    problem_ = sim::Observe(sc, 0.1, 3);
    auto sol = calib::Solve(problem_, {});
    EXPECT_TRUE(sol.ok());
    file_ = {"2026-12-16T00:00:00.000Z", sc.scene.image_size, *sol, "sessions/x"};
    file_.solution.report.warnings.push_back("a <b>bold</b> & odd warning");
    file_.quality = calib::ToJson(calib::AssessQuality(*sol, sc.scene.image_size, {}));
    chart_ = sc.scene.chart;
    return CalibrationReport(file_, problem_, chart_, {});
  }
  calib::Problem problem_;
  calib::CalibrationFile file_;
  calib::Chart chart_;
};

TEST_F(ReportTest, WritesThePageTheViewsAndTheCharts) {
  const Report r = Solved();
  ASSERT_EQ(r.views.size(), 3u);
  auto index = Write(r, dir_ / "report");
  ASSERT_TRUE(index.ok()) << index.error().message;
  EXPECT_EQ(*index, dir_ / "report" / "index.html");
  const std::string html = Slurp(*index);
  char ku[32];
  std::snprintf(ku, sizeof ku, "%.3f &plusmn; %.3f", file_.solution.calibration.intrinsics.ku,
                file_.solution.stddev.intrinsics[calib::kKu]);
  EXPECT_NE(html.find(ku), std::string::npos) << ku;
  EXPECT_NE(html.find("a &lt;b&gt;bold&lt;/b&gt; &amp; odd warning"), std::string::npos);
  EXPECT_EQ(html.find("predicted "), std::string::npos);  // not a planned run
  // The verdict, first, with its reasons (the paper's sequence at 0.1 px
  // of noise, five times the shipped head's: poor).
  EXPECT_NE(html.find("<p class=\"verdict bad\">poor: a point at 5 m is imaged within"),
            std::string::npos)
      << html.substr(0, 3000);
  EXPECT_EQ(html.find("<b>bold"), std::string::npos);
  // Nothing from the network: every src is a file beside it.
  for (size_t at = html.find("src=\""); at != std::string::npos; at = html.find("src=\"", at + 1)) {
    const std::string src = html.substr(at + 5, html.find('"', at + 5) - at - 5);
    EXPECT_EQ(src.find(':'), std::string::npos) << src;
    EXPECT_TRUE(fs::exists(dir_ / "report" / src)) << src;
  }
  EXPECT_NE(html.find("<h2>Uncertainty</h2>"), std::string::npos);
  // The bars as tall as the scatter beside them: level, at one scale.
  auto height_of = [&](const char* svg) {
    const std::string text = Slurp(dir_ / "report" / svg);
    const size_t at = text.find(" height=\"");
    return at == std::string::npos ? std::string() : text.substr(at, text.find('"', at + 9) - at);
  };
  EXPECT_EQ(height_of("rms.svg"), height_of("residuals.svg"));
  EXPECT_FALSE(height_of("rms.svg").empty());
  for (const char* svg : {"residuals.svg", "rms.svg", "uncertainty.svg", "pointing.svg"}) {
    const std::string text = Slurp(dir_ / "report" / svg);
    EXPECT_NE(text.find("<svg"), std::string::npos) << svg;
  }
  // View 1 without its image: a grey canvas of the image's size, with a
  // green ring around each corner found and an orange residual from each
  // projection.
  const cv::Mat view = cv::imread((dir_ / "report" / "view-0.png").string(), cv::IMREAD_COLOR);
  ASSERT_EQ(view.cols, 1280);
  ASSERT_EQ(view.rows, 960);
  const Eigen::Vector2d corner = problem_.views[0].image[0];
  int green = 0, orange = 0;
  for (int dy = -8; dy <= 8; ++dy) {
    for (int dx = -8; dx <= 8; ++dx) {
      const cv::Vec3b p =
          view.at<cv::Vec3b>(static_cast<int>(corner.y()) + dy, static_cast<int>(corner.x()) + dx);
      green += p[1] > 150 && p[0] < 80 && p[2] < 80;
      orange += p[2] > 200 && p[1] > 60 && p[1] < 180 && p[0] < 80;
    }
  }
  EXPECT_GT(green, 5);
  EXPECT_GT(orange, 2);
  // The legend names the magnification.
  EXPECT_EQ(view.at<cv::Vec3b>(950, 20), cv::Vec3b(0, 0, 0));
}

// A planned run's page shows the sigmas its plan predicted beside those
// achieved.
TEST_F(ReportTest, APlannedRunShowsItsPredictedSigmasBesideTheAchieved) {
  Solved();
  calib::Uncertainty predicted = file_.solution.stddev;
  predicted.intrinsics[calib::kKu] = 0.1234;
  file_.predicted_stddev = predicted;
  const Report r = CalibrationReport(file_, problem_, chart_, {});
  auto index = Write(r, dir_ / "report");
  ASSERT_TRUE(index.ok());
  const std::string html = Slurp(*index);
  char ku[96];
  std::snprintf(ku, sizeof ku,
                "sigma of k<sub>u</sub> (px)</th><td>predicted 0.1234, achieved %.4f",
                file_.solution.stddev.intrinsics[calib::kKu]);
  EXPECT_NE(html.find(ku), std::string::npos) << ku;
  EXPECT_NE(html.find("sigma of the hand-eye translation (mm)"), std::string::npos);
}

TEST_F(ReportTest, AVerificationShowsItsVerdictAndExpectations) {
  (void)Solved();
  const calib::PointingModel model = calib::PointingModelOf(file_.solution);
  std::vector<calib::VerifyView> views;
  for (const calib::View& v : problem_.views) views.push_back({*v.pan_tilt, v.world, v.image});
  views[1].measured[0] += Eigen::Vector2d(30, 0);  // one corner far off
  auto v = calib::Verify(model, file_.solution.report.image_sigma_px, views);
  ASSERT_TRUE(v.ok());
  ASSERT_FALSE(v->ok);
  const Report r = VerificationReport(*v, file_, views, chart_, {});
  ASSERT_TRUE(r.verdict.has_value());
  EXPECT_FALSE(r.verdict_ok);
  ASSERT_TRUE(r.views[1].expected_rms_px.has_value());
  auto index = Write(r, dir_ / "verify");
  ASSERT_TRUE(index.ok());
  const std::string html = Slurp(*index);
  EXPECT_NE(html.find("class=\"verdict bad\">worse than expected: factor "), std::string::npos);
  EXPECT_NE(Slurp(dir_ / "verify" / "rms.svg").find("<svg"), std::string::npos);
}

// The magnification's legend keeps off the chart: in the bottom left
// corner unless the view's points are there, then in another.
TEST_F(ReportTest, TheLegendTakesACornerTheChartLeavesFree) {
  auto black = [](const cv::Mat& img, const cv::Rect& r) {
    int n = 0;
    for (int y = r.y; y < r.y + r.height; ++y) {
      for (int x = r.x; x < r.x + r.width; ++x) n += img.at<cv::Vec3b>(y, x) == cv::Vec3b(0, 0, 0);
    }
    return n;
  };
  const cv::Rect bottom_left(14, 440, 120, 20), bottom_right(500, 440, 120, 20);
  for (const bool chart_bottom_left : {false, true}) {
    Report r;
    r.title = "legend";
    r.image_size = {640, 480};
    ReportView v;
    v.caption = "view 0";
    for (int i = 0; i < 9; ++i) {
      for (int j = 0; j < 6; ++j) {
        const Eigen::Vector2d p = chart_bottom_left ? Eigen::Vector2d(20 + 20 * i, 360 + 20 * j)
                                                    : Eigen::Vector2d(240 + 20 * i, 190 + 20 * j);
        v.measured.push_back(p);
        v.predicted.push_back(p + Eigen::Vector2d(0.1, -0.1));
      }
    }
    r.views.push_back(v);
    const fs::path dir = dir_ / (chart_bottom_left ? "moved" : "centred");
    ASSERT_TRUE(Write(r, dir).ok());
    const cv::Mat img = cv::imread((dir / "view-0.png").string(), cv::IMREAD_COLOR);
    ASSERT_EQ(img.cols, 640);
    if (chart_bottom_left) {
      EXPECT_LT(black(img, bottom_left), 100);
      EXPECT_GT(black(img, bottom_right), 1000);
    } else {
      EXPECT_GT(black(img, bottom_left), 1000);
      EXPECT_LT(black(img, bottom_right), 100);
    }
  }
}

// The page in a real browser: headless Chromium (scripts/bootstrap installs
// it) renders it, views and charts included, in a few seconds.
TEST_F(ReportTest, ChromiumRendersThePage) {
  if (std::system("command -v chromium > /dev/null 2>&1") != 0) {
    GTEST_SKIP() << "chromium is not installed (scripts/bootstrap installs it)";
  }
  auto index = Write(Solved(), dir_ / "report");
  ASSERT_TRUE(index.ok());
  const fs::path shot = dir_ / "shot.png";
  const std::string command =
      "timeout -k 5 60 chromium --headless --no-sandbox --disable-gpu --hide-scrollbars "
      "--user-data-dir=" +
      (dir_ / "chromium").string() + " --window-size=1400,2600 --screenshot=" + shot.string() +
      " file://" + index->string() + " > " + (dir_ / "chromium.log").string() + " 2>&1";
  ASSERT_EQ(std::system(command.c_str()), 0) << Slurp(dir_ / "chromium.log");
  const cv::Mat page = cv::imread(shot.string(), cv::IMREAD_COLOR);
  ASSERT_EQ(page.cols, 1400);
  // The charts' bars (view 1's blue, view 2's orange) and the views' grey
  // canvases are on the page: the images loaded.
  int blue = 0, orange = 0, grey = 0;
  for (int y = 0; y < page.rows; ++y) {
    for (int x = 0; x < page.cols; ++x) {
      const cv::Vec3b p = page.at<cv::Vec3b>(y, x);
      blue += std::abs(p[2] - 31) < 12 && std::abs(p[1] - 119) < 12 && std::abs(p[0] - 181) < 12;
      orange += std::abs(p[2] - 255) < 12 && std::abs(p[1] - 128) < 12 && std::abs(p[0] - 13) < 14;
      grey += p[0] == p[1] && p[1] == p[2] && std::abs(p[0] - 96) < 3;
    }
  }
  std::cout << "page pixels: " << blue << " blue, " << orange << " orange, " << grey << " grey\n";
  EXPECT_GT(blue, 1000);
  EXPECT_GT(orange, 1000);
  EXPECT_GT(grey, 100000);
  // The uncertainty maps: cells in the colours of their ramp (dark blue,
  // teal, green, yellow), from its lower half and from its upper half.
  const auto ramp = RampPixels(page);
  std::cout << "map pixels: " << ramp[0] << " in the ramp's lower half, " << ramp[1]
            << " in its upper half\n";
  EXPECT_GT(ramp[0], 5000);
  EXPECT_GT(ramp[1], 5000);
  EXPECT_GT(ramp[0] + ramp[1], 100000);  // two maps of some 500 x 375
}

}  // namespace
}  // namespace pthead::report
