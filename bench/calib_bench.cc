// Accuracy and speed of pthead's calibration against OpenCV's pipeline
// (calibrateCamera, then calibrateHandEye) on the same seeded synthetic data,
// with the Cramer-Rao bound of each scenario. Prints a table; no pass/fail.
//
//   calib_bench [--runs N] [--sigma PX] [--ea-runs N]
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "pthead/calib/files.h"
#include "pthead/calib/images.h"
#include "pthead/calib/solver.h"
#include "pthead/sim/scenarios.h"

using namespace pthead;
using calib::Rigid;
namespace fs = std::filesystem;

namespace {

double Seconds(const std::function<void()>& f) {
  const auto t0 = std::chrono::steady_clock::now();
  f();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Squared errors summed over runs; Rms() divides by the runs that succeeded.
struct Errors {
  double f2 = 0, pp2 = 0, rot2 = 0, t2 = 0, seconds = 0;
  int runs = 0, failures = 0;

  void Add(const calib::Calibration& est, const calib::Calibration& truth, double s) {
    const auto& a = est.intrinsics;
    const auto& b = truth.intrinsics;
    f2 += 0.5 * (std::pow(a.ku - b.ku, 2) + std::pow(a.kv - b.kv, 2));
    pp2 += std::pow(a.u0 - b.u0, 2) + std::pow(a.v0 - b.v0, 2);
    rot2 += std::pow(calib::RadToDeg(calib::RotationAngle(est.camera_from_robot.R.transpose() *
                                                          truth.camera_from_robot.R)),
                     2);
    t2 += (est.camera_from_robot.t - truth.camera_from_robot.t).squaredNorm() * 1e6;
    seconds += s;
    ++runs;
  }
  void Print(const char* name) const {
    if (runs == 0) {
      std::printf("  %-22s failed in all %d runs\n", name, failures);
      return;
    }
    std::printf("  %-22s %9.3f %9.3f %11.4f %10.2f %10.2f", name, std::sqrt(f2 / runs),
                std::sqrt(pp2 / runs), std::sqrt(rot2 / runs), std::sqrt(t2 / runs),
                1e3 * seconds / runs);
    if (failures > 0) std::printf("   (%d runs failed)", failures);
    std::printf("\n");
  }
};

// OpenCV's pipeline as a user would run it: calibrateCamera (pinhole, no
// distortion) then calibrateHandEye with the robot's poses.
bool OpenCvPipeline(const calib::Problem& p, int handeye_method, calib::Calibration* out) {
  std::vector<std::vector<cv::Point3f>> obj;
  std::vector<std::vector<cv::Point2f>> img;
  bool planar = true;
  for (const auto& v : p.views) {
    obj.emplace_back();
    img.emplace_back();
    for (size_t j = 0; j < v.world.size(); ++j) {
      obj.back().emplace_back(static_cast<float>(v.world[j].x()),
                              static_cast<float>(v.world[j].y()),
                              static_cast<float>(v.world[j].z()));
      img.back().emplace_back(static_cast<float>(v.image[j].x()),
                              static_cast<float>(v.image[j].y()));
      planar &= v.world[j].z() == 0;
    }
  }
  const cv::Size size(p.image_size.width, p.image_size.height);
  int flags = cv::CALIB_ZERO_TANGENT_DIST | cv::CALIB_FIX_K1 | cv::CALIB_FIX_K2 | cv::CALIB_FIX_K3;
  cv::Mat K = (cv::Mat_<double>(3, 3) << size.width, 0, 0.5 * (size.width - 1), 0, size.width,
               0.5 * (size.height - 1), 0, 0, 1);
  if (!planar) flags |= cv::CALIB_USE_INTRINSIC_GUESS;  // OpenCV needs a guess for 3D rigs
  cv::Mat dist = cv::Mat::zeros(5, 1, CV_64F);
  std::vector<cv::Mat> rvecs, tvecs;
  try {
    cv::calibrateCamera(obj, img, size, K, dist, rvecs, tvecs, flags);
    std::vector<cv::Mat> Rg2b, tg2b, Rt2c, tt2c;
    for (size_t k = 0; k < p.views.size(); ++k) {
      cv::Mat R(3, 3, CV_64F), t(3, 1, CV_64F), Rc;
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) R.at<double>(r, c) = p.views[k].base_from_robot.R(r, c);
        t.at<double>(r) = p.views[k].base_from_robot.t(r);
      }
      cv::Rodrigues(rvecs[k], Rc);
      Rg2b.push_back(R);
      tg2b.push_back(t);
      Rt2c.push_back(Rc);
      tt2c.push_back(tvecs[k]);
    }
    cv::Mat Rc2g, tc2g;
    cv::calibrateHandEye(Rg2b, tg2b, Rt2c, tt2c, Rc2g, tc2g,
                         static_cast<cv::HandEyeCalibrationMethod>(handeye_method));
    Rigid robot_from_camera;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) robot_from_camera.R(r, c) = Rc2g.at<double>(r, c);
      robot_from_camera.t(r) = tc2g.at<double>(r);
    }
    out->camera_from_robot = robot_from_camera.Inverse();
    out->intrinsics = {
        K.at<double>(0, 0), K.at<double>(1, 1), K.at<double>(0, 2), K.at<double>(1, 2), 0, {}};
  } catch (const cv::Exception&) {
    return false;
  }
  return std::isfinite(out->camera_from_robot.t.norm()) && std::isfinite(out->intrinsics.ku);
}

void PrintBound(const calib::Solution& crb) {
  const auto& u = crb.stddev;
  std::printf(
      "  %-22s %9.3f %9.3f %11.4f %10.2f\n", "Cramer-Rao bound",
      std::sqrt(0.5 *
                (std::pow(u.intrinsics[calib::kKu], 2) + std::pow(u.intrinsics[calib::kKv], 2))),
      std::hypot(u.intrinsics[calib::kU0], u.intrinsics[calib::kV0]),
      u.camera_from_robot_rotation_deg.norm(), u.camera_from_robot_translation_m.norm() * 1e3);
}

void Scenario(const sim::Scenario& s, int runs, int ea_runs, double sigma) {
  std::printf("\n%s: %zu views, %zu points a view, sigma %.2f px on u and v, %d runs\n",
              s.name.c_str(), s.poses.size(), s.scene.chart.WorldPoints().size(), sigma, runs);
  std::printf("  %-22s %9s %9s %11s %10s %10s\n", "RMS error of", "f (px)", "pp (px)",
              "X rot (deg)", "X t (mm)", "time (ms)");
  const calib::Calibration truth = sim::TruthOf(s);
  calib::SolveOptions bound_options;
  bound_options.image_sigma_px = sigma;
  auto crb = calib::Refine(sim::ProjectViews(s.scene, s.poses, 0.0, 1), truth, bound_options);
  if (crb) PrintBound(*crb);

  Errors lm, closed, ea, cv_tsai, cv_park, cv_daniilidis;
  for (int r = 0; r < runs; ++r) {
    const calib::Problem p =
        sim::ProjectViews(s.scene, s.poses, sigma, 100 + static_cast<uint64_t>(r));
    calib::SolveOptions o;
    o.compute_stddev = false;
    Result<calib::Solution> sol = MakeError(ErrorCode::kInternal, "");
    double t = Seconds([&] { sol = calib::Solve(p, o); });
    if (sol) {
      lm.Add(sol->calibration, truth, t);
      closed.Add(sol->initial, truth, 0);
    } else {
      ++lm.failures;
    }
    if (r < ea_runs) {
      o.method = calib::Method::kEa;
      t = Seconds([&] { sol = calib::Solve(p, o); });
      if (sol)
        ea.Add(sol->calibration, truth, t);
      else
        ++ea.failures;
    }
    for (auto [method, errors] : {std::pair{cv::CALIB_HAND_EYE_TSAI, &cv_tsai},
                                  std::pair{cv::CALIB_HAND_EYE_PARK, &cv_park},
                                  std::pair{cv::CALIB_HAND_EYE_DANIILIDIS, &cv_daniilidis}}) {
      calib::Calibration c;
      bool ok = false;
      t = Seconds([&] { ok = OpenCvPipeline(p, method, &c); });
      if (ok)
        errors->Add(c, truth, t);
      else
        ++errors->failures;
    }
  }
  lm.Print("pthead lm");
  ea.Print(("pthead ea (" + std::to_string(ea_runs) + " runs)").c_str());
  closed.Print("pthead closed-form");
  cv_tsai.Print("opencv + TSAI");
  cv_park.Print("opencv + PARK");
  cv_daniilidis.Print("opencv + DANIILIDIS");
}

// A whole offline solve from images (pthead-calibrate solve) against
// OpenCV's detection and calibration of the same three images.
void WholePipeline() {
  const sim::Scenario s = sim::PaperScenario();
  const fs::path dir = fs::temp_directory_path() / ("pthead-bench-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  calib::Session session;
  session.chart = s.scene.chart;
  session.image_size = s.scene.image_size;
  const long steps[3][2] = {{0, 0}, {0, 694}, {694, 694}};
  sim::RenderOptions ro;
  ro.noise_sigma = 0.004;
  for (int k = 0; k < 3; ++k) {
    calib::SessionView v;
    v.pan_steps = steps[k][0];
    v.tilt_steps = steps[k][1];
    v.image = "view-" + std::to_string(k) + ".png";
    cv::imwrite(
        (dir / v.image).string(),
        *sim::Render(s.scene, s.scene.CameraFromWorld(calib::BaseFromRobot(session, v)), ro));
    session.views.push_back(v);
  }
  (void)calib::WriteSession(session, dir / "session.json");
  const calib::Calibration truth = sim::TruthOf(s);

  // Each pipeline runs 5 times after a warm-up; the fastest run counts.
  Errors ours, theirs;
  double detect_s = 1e9, our_detect_s = 1e9, t_ours = 1e9, t_theirs = 1e9;
  for (int rep = 0; rep < 6; ++rep) {
    Errors o, t;
    double our_detect = 0;
    const double a = Seconds([&] {
      auto read = calib::ReadSession(dir / "session.json");
      Result<calib::Problem> problem = MakeError(ErrorCode::kInternal, "");
      our_detect = Seconds([&] { problem = calib::BuildProblem(*read, dir); });
      auto sol = calib::Solve(*problem, calib::SolveOptions{});
      if (sol) o.Add(sol->calibration, truth, 0);
    });
    calib::Problem cv_problem;
    cv_problem.image_size = s.scene.image_size;
    double d = 0;
    const double b = Seconds([&] {
      d = Seconds([&] {
        for (size_t k = 0; k < 3; ++k) {
          const cv::Mat img =
              cv::imread((dir / session.views[k].image).string(), cv::IMREAD_GRAYSCALE);
          std::vector<cv::Point2f> c;
          cv::findChessboardCorners(img, cv::Size(9, 6), c,
                                    cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE);
          cv::cornerSubPix(
              img, c, cv::Size(11, 11), cv::Size(-1, -1),
              cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.001));
          calib::View v;
          v.base_from_robot = calib::BaseFromRobot(session, session.views[k]);
          v.world = s.scene.chart.WorldPoints();
          for (const auto& p : c) v.image.emplace_back(p.x, p.y);
          cv_problem.views.push_back(v);
        }
      });
      calib::Calibration c;
      if (OpenCvPipeline(cv_problem, cv::CALIB_HAND_EYE_PARK, &c)) t.Add(c, truth, 0);
    });
    if (rep == 0) continue;  // warm-up: first image decode, first allocations
    ours = o;
    theirs = t;
    t_ours = std::min(t_ours, a);
    t_theirs = std::min(t_theirs, b);
    detect_s = std::min(detect_s, d);
    our_detect_s = std::min(our_detect_s, our_detect);
  }
  std::printf("\nwhole offline solve of a 3-view session of 1280x960 images (best of 5)\n");
  std::printf(
      "  pthead-calibrate solve (read and detect + saddle refinement %.0f ms, LM, sigmas): "
      "%.0f ms\n",
      1e3 * our_detect_s, 1e3 * t_ours);
  std::printf(
      "  OpenCV (findChessboardCorners + cornerSubPix %.0f ms, calibrateCamera + PARK): %.0f ms\n",
      1e3 * detect_s, 1e3 * t_theirs);
  std::printf("  %-22s %9s %9s %11s %10s\n", "error of", "f (px)", "pp (px)", "X rot (deg)",
              "X t (mm)");
  ours.Print("pthead");
  theirs.Print("opencv + PARK");
  fs::remove_all(dir);
}

}  // namespace

int main(int argc, char** argv) {
  int runs = 100, ea_runs = 20;
  double sigma = 0.5;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--runs"))
      runs = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--ea-runs"))
      ea_runs = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--sigma"))
      sigma = std::atof(argv[i + 1]);
  }
  std::printf(
      "pthead calibration benchmark: errors against the ground truth; X is "
      "camera_from_robot\n");
  for (const auto& s : {sim::PaperScenario(), sim::SixViewScenario(), sim::NonCoplanarScenario()}) {
    Scenario(s, runs, ea_runs, sigma);
  }
  WholePipeline();
  return 0;
}
