#include "pthead/calib/files.h"
#include "pthead/calib/images.h"

#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "pthead/calib/json_io.h"
#include "pthead/sim/scenarios.h"
#include "test_support.h"

namespace pthead::calib {
namespace {

namespace fs = std::filesystem;

class Files : public pthead::test::TempDirTest {
 protected:
  void Write(const std::string& name, const std::string& text) {
    std::ofstream(dir_ / name) << text;
  }
  std::string ErrorOf(const std::string& text) {
    Write("session.json", text);
    auto s = ReadSession(dir_ / "session.json");
    return s.ok() ? std::string("(read fine)") : s.error().message;
  }
};

const char* kGood = R"({
  "format": "pthead-session/1",
  "created": "2026-12-13T03:04:05.123Z",
  "chart": {"type": "chessboard", "inner_corners": [9, 6], "square_size_m": 0.025},
  "image_size": [1280, 960],
  "step_deg": 0.0072,
  "future_member": {"ignored": true},
  "views": [
    {"pan_steps": 0, "tilt_steps": 0, "image": "view-0.png"},
    {"pan_deg": 0.0, "tilt_deg": 5.0, "image": "view-1.png"},
    {"base_from_robot": {"R": [[1,0,0],[0,1,0],[0,0,1]], "t": [0, 0, 0.001]},
     "points": {"world": [[0,0,0],[0.025,0,0]], "image": [[612.31, 401.77], [640.02, 402.10]]}}
  ]
})";

TEST_F(Files, ReadsTheSpecExampleAndIgnoresUnknownMembers) {
  Write("session.json", kGood);
  auto s = ReadSession(dir_ / "session.json");
  ASSERT_TRUE(s.ok()) << s.error().message;
  EXPECT_EQ(s->chart.cols, 9);
  EXPECT_EQ(s->image_size.width, 1280);
  ASSERT_EQ(s->views.size(), 3u);
  EXPECT_EQ(s->views[0].pose_form, SessionView::PoseForm::kSteps);
  EXPECT_EQ(s->views[1].pose_form, SessionView::PoseForm::kDegrees);
  EXPECT_EQ(s->views[2].pose_form, SessionView::PoseForm::kRigid);
  EXPECT_EQ(s->views[2].points.size(), 2u);
  EXPECT_NEAR(s->views[2].points[1].x(), 640.02, 1e-12);
  // 694 steps is 4.9968 degrees: the angle is steps times step_deg.
  SessionView v;
  v.tilt_steps = 694;
  EXPECT_TRUE(BaseFromRobot(*s, v).R.isApprox(RotationX(DegToRad(694 * 0.0072)), 1e-15));
}

TEST_F(Files, EachAxisMayHaveItsOwnStepAndTheWriterKeepsThem) {
  // files.md: an axis's own key overrides step_deg for that axis.
  std::string per_axis = kGood;
  per_axis.replace(per_axis.find("\"step_deg\": 0.0072,"), 19,
                   "\"step_deg\": 0.0072, \"tilt_step_deg\": 0.0128571,");
  Write("session.json", per_axis);
  auto s = ReadSession(dir_ / "session.json");
  ASSERT_TRUE(s.ok()) << s.error().message;
  EXPECT_DOUBLE_EQ(s->pan_step_deg, 0.0072);
  EXPECT_DOUBLE_EQ(s->tilt_step_deg, 0.0128571);
  SessionView v;
  v.pan_steps = 100;
  v.tilt_steps = 389;
  EXPECT_TRUE(BaseFromRobot(*s, v).R.isApprox(
      BaseFromRobot(DegToRad(100 * 0.0072), DegToRad(389 * 0.0128571)).R, 1e-15));
  ASSERT_TRUE(WriteSession(*s, dir_ / "again.json").ok());
  auto again = ReadSession(dir_ / "again.json");
  ASSERT_TRUE(again.ok()) << again.error().message;
  EXPECT_DOUBLE_EQ(again->pan_step_deg, 0.0072);
  EXPECT_DOUBLE_EQ(again->tilt_step_deg, 0.0128571);
  // Step positions need a step for both axes.
  std::string tilt_only = kGood;
  tilt_only.replace(tilt_only.find("\"step_deg\": 0.0072,"), 19, "\"tilt_step_deg\": 0.0072,");
  EXPECT_NE(ErrorOf(tilt_only).find("step_deg: missing"), std::string::npos) << ErrorOf(tilt_only);
}

TEST_F(Files, ErrorsNameTheFileThePathAndWhatWasExpected) {
  const std::string f = (dir_ / "session.json").string();
  EXPECT_EQ(ErrorOf("{"),
            f + ": not valid JSON (" + ErrorOf("{").substr(ErrorOf("{").find('(') + 1));
  // A number beyond a double (found by fuzz_config): an error, not a crash.
  EXPECT_NE(ErrorOf(R"({"format": "pthead-session/1", "step_deg": 1e400})").find("number overflow"),
            std::string::npos);
  std::string bad = kGood;
  bad.replace(bad.find("\"tilt_steps\": 0,"), 16, "\"tilt_steps\": \"0\",");
  EXPECT_EQ(ErrorOf(bad), f + ": $.views[0].tilt_steps: expected an integer, got a string");
  bad = kGood;
  bad.replace(bad.find("[9, 6]"), 6, "[9]");
  EXPECT_EQ(ErrorOf(bad), f + ": $.chart.inner_corners: expected [cols, rows], got an array of 1");
  bad = kGood;
  bad.replace(bad.find("pthead-session/1"), 16, "pthead-session/9");
  EXPECT_NE(ErrorOf(bad).find("$.format: expected \"pthead-session/1\""), std::string::npos);
  bad = kGood;
  bad.replace(bad.find("\"pan_deg\": 0.0, "), 16, "\"pan_steps\": 0, ");
  EXPECT_NE(ErrorOf(bad).find("$.views[1]: expected exactly one pose"), std::string::npos);
  bad = kGood;  // a misspelt member would leave its axis at 0
  bad.replace(bad.find("\"tilt_steps\": 0,"), 16, "\"til_steps\": 9,");
  EXPECT_EQ(ErrorOf(bad), f + ": $.views[0].til_steps: unknown member; did you mean tilt_steps?");
  bad = kGood;
  bad.replace(bad.find("\"views\""), 7, "\"frames_per_view\": 0, \"views\"");
  EXPECT_EQ(ErrorOf(bad), f + ": $.frames_per_view: expected an integer from 1 to 64, got 0");
  bad = kGood;  // a member of a newer writer is read without complaint (files.md)
  bad.replace(bad.find("\"tilt_steps\": 0,"), 16, "\"tilt_steps\": 0, \"exposure_us\": 800,");
  EXPECT_EQ(ErrorOf(bad), "(read fine)");
  bad = kGood;
  bad.replace(bad.find("[[1,0,0]"), 8, "[[2,0,0]");
  EXPECT_NE(ErrorOf(bad).find("$.views[2].base_from_robot.R: expected a rotation matrix"),
            std::string::npos);
  bad = kGood;
  bad.replace(bad.find("\"image\": \"view-0.png\""), 21, "\"image\": \"/etc/passwd\"");
  EXPECT_NE(ErrorOf(bad).find("$.views[0].image: expected a path relative"), std::string::npos);
  EXPECT_NE(ErrorOf(R"({"format": "pthead-session/1"})").find("$.chart: missing"),
            std::string::npos);
  // Which of two values was meant cannot be told; nor what follows a NUL.
  bad = kGood;
  bad.replace(bad.find("\"tilt_steps\": 0,"), 16, "\"tilt_steps\": 0, \"tilt_steps\": 9,");
  EXPECT_EQ(ErrorOf(bad), f + ": $.views[0].tilt_steps appears twice; keep one of them");
  EXPECT_EQ(
      ErrorOf(std::string(kGood) + std::string("\0{\"views\": []}", 14)),
      f + ": not valid JSON (a NUL byte at byte " + std::to_string(std::strlen(kGood) + 1) + ")");
  auto missing = ReadSession(dir_ / "nope.json");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.error().code, ErrorCode::kNotFound);
}

TEST_F(Files, SessionRoundTripsAndBuildsAProblemFromImages) {
  const sim::Scenario sc = sim::PaperScenario();
  Session s;
  s.chart = sc.scene.chart;
  s.image_size = sc.scene.image_size;
  const long steps[3][2] = {{0, 0}, {0, 694}, {694, 694}};
  for (int k = 0; k < 3; ++k) {
    SessionView v;
    v.pan_steps = steps[k][0];
    v.tilt_steps = steps[k][1];
    v.image = "view-" + std::to_string(k) + ".png";
    auto img = sim::Render(sc.scene, sc.scene.CameraFromWorld(BaseFromRobot(s, v)), {});
    ASSERT_TRUE(img.ok());
    cv::imwrite((dir_ / v.image).string(), *img);
    s.views.push_back(v);
  }
  s.frames_per_view = 4;
  ASSERT_TRUE(WriteSession(s, dir_ / "session.json").ok());
  auto back = ReadSession(dir_ / "session.json");
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(back->views[2].pan_steps, 694);
  EXPECT_EQ(back->frames_per_view, 4);
  auto problem = BuildProblem(*back, dir_);
  ASSERT_TRUE(problem.ok()) << problem.error().message;
  ASSERT_EQ(problem->views[1].image.size(), 54u);
  EXPECT_TRUE(problem->views[0].pose_exact);
  ASSERT_TRUE(problem->views[2].pan_tilt.has_value());  // for the axes kinematics
  EXPECT_DOUBLE_EQ(problem->views[2].pan_tilt->tilt_rad, DegToRad(694 * 0.0072));

  // An image of the wrong size, and a missing one, name the view.
  cv::imwrite((dir_ / "view-1.png").string(), cv::Mat(480, 640, CV_8U, cv::Scalar(0)));
  auto wrong = BuildProblem(*back, dir_);
  ASSERT_FALSE(wrong.ok());
  EXPECT_EQ(wrong.error().message,
            "view 1 (view-1.png): the image is 640x480 but the session's image_size is 1280x960");
  fs::remove(dir_ / "view-2.png");
  back->views[1].image = "view-0.png";
  auto gone = BuildProblem(*back, dir_);
  ASSERT_FALSE(gone.ok());
  EXPECT_NE(gone.error().message.find("view 2 (view-2.png): image file"), std::string::npos);
}

TEST_F(Files, CalibrationRoundTrips) {
  sim::SimPanTiltConfig head;
  head.axis_skew_deg = 0.2;
  head.tilt_axis_offset_m = Eigen::Vector3d(0, 0, 0.01);
  const sim::Scenario sc =
      sim::PanTiltScenario("skewed", sim::Scene{}, head, sim::PaperAngles(0, 0, 5, 0.0072));
  SolveOptions axes;
  axes.kinematics = KinematicsModel::kAxes;
  auto sol = Solve(sim::Observe(sc, 0.5, 3), axes);
  ASSERT_TRUE(sol.ok());
  ASSERT_EQ(sol->calibration.kinematics.model, KinematicsModel::kAxes);
  CalibrationFile out{NowIso8601(), sc.scene.image_size, *sol, "sessions/x"};
  out.predicted_stddev = sol->stddev;  // as a planned run keeps its prediction
  out.predicted_stddev->intrinsics[kKu] *= 0.9;
  out.lens = {{"focus", 42}, {"zoom", 100}};
  ASSERT_TRUE(WriteCalibration(out, dir_ / "calibration.json").ok());
  auto in = ReadCalibration(dir_ / "calibration.json");
  ASSERT_TRUE(in.ok()) << in.error().message;
  EXPECT_EQ(in->solution.calibration.intrinsics.ku, sol->calibration.intrinsics.ku);
  EXPECT_TRUE(in->solution.calibration.camera_from_robot.R.isApprox(
      sol->calibration.camera_from_robot.R, 1e-15));
  EXPECT_EQ(in->solution.report.per_view_rms_px, sol->report.per_view_rms_px);
  EXPECT_EQ(in->solution.stddev.intrinsics[kKu], sol->stddev.intrinsics[kKu]);
  EXPECT_EQ(in->session, "sessions/x");
  ASSERT_TRUE(in->predicted_stddev.has_value());
  EXPECT_EQ(in->predicted_stddev->intrinsics[kKu], 0.9 * sol->stddev.intrinsics[kKu]);
  EXPECT_EQ(in->created.size(), 24u);  // 2026-12-13T03:04:05.123Z
  EXPECT_EQ(in->lens, out.lens);

  auto doc = json_io::ReadFile((dir_ / "calibration.json").string());
  ASSERT_TRUE(doc.ok());
  for (const char* key :
       {"format", "created", "image_size", "intrinsics", "camera_from_robot", "camera_from_world",
        "rms_px", "per_view_rms_px", "stddev", "method", "predicted_stddev", "camera"}) {
    EXPECT_TRUE(doc->contains(key)) << key;
  }
  // Read back whole: every member the writer wrote, as it wrote it.
  const auto back = nlohmann::json::parse(CalibrationToJson(*in));
  for (const auto& [key, value] : doc->items()) {
    EXPECT_EQ(back.value(key, nlohmann::json()), value) << key;
  }
  EXPECT_EQ(back.size(), doc->size());
  EXPECT_NE((*doc)["stddev"]["camera_from_world"]["translation_m"][2], 0.0);
  EXPECT_NE((*doc)["initial"]["rms_px"], 0.0);
  EXPECT_GT((*doc)["solver"]["iterations"], 0);
  EXPECT_EQ((*doc)["method"], "lm");
  ASSERT_EQ((*doc)["base_from_robot"].size(), 3u);
  EXPECT_EQ((*doc)["base_from_robot"][0]["t"].size(), 3u);
  EXPECT_EQ((*doc)["intrinsics"]["distortion"].size(), 5u);
  EXPECT_EQ((*doc)["stddev"]["camera_from_robot"]["rotation_deg"].size(), 3u);
  // The kinematics as conventions.md writes them.
  EXPECT_EQ((*doc)["kinematics"]["model"], "axes");
  EXPECT_DOUBLE_EQ((*doc)["kinematics"]["axis_skew_deg"].get<double>(),
                   RadToDeg(sol->calibration.kinematics.axis_skew_rad));
  EXPECT_EQ((*doc)["kinematics"]["axis_offset_m"], sol->calibration.kinematics.axis_offset_m);
  EXPECT_EQ((*doc)["stddev"]["kinematics"]["axis_skew_deg"], sol->stddev.axis_skew_deg);
  EXPECT_GT((*doc)["stddev"]["kinematics"]["axis_offset_m"], 0.0);
  EXPECT_EQ(in->solution.calibration.kinematics.model, KinematicsModel::kAxes);
  // The covariance the sigmas come from, named, and each view's angles.
  const Covariance& cov = in->solution.stddev.covariance;
  ASSERT_EQ(cov.parameters.size(), 18u);  // ku kv u0 v0, two transforms, skew and offset
  EXPECT_EQ(cov.parameters[0], "ku");
  EXPECT_EQ(cov.parameters[6], "camera_from_robot.rz");
  EXPECT_EQ(cov.parameters[17], "axis_offset");
  EXPECT_EQ(cov.matrix, sol->stddev.covariance.matrix);
  EXPECT_NEAR(std::sqrt(cov.matrix(0, 0)), sol->stddev.intrinsics[kKu], 1e-9);
  EXPECT_NEAR(RadToDeg(std::sqrt(cov.matrix(6, 6))), sol->stddev.camera_from_robot_rotation_deg.z(),
              1e-9);
  EXPECT_NEAR(std::sqrt(cov.matrix(15, 15)), sol->stddev.camera_from_world_translation_m.z(),
              1e-12);
  EXPECT_NEAR(RadToDeg(std::sqrt(cov.matrix(16, 16))), sol->stddev.axis_skew_deg, 1e-12);
  ASSERT_EQ(in->solution.pan_tilt.size(), 3u);
  ASSERT_TRUE(in->solution.pan_tilt[2].has_value());
  EXPECT_NEAR(in->solution.pan_tilt[2]->pan_rad, sc.angles[2].pan_rad, 1e-15);
  for (const char* bad_cov : {R"({"parameters": ["ku", "ku"], "matrix": [[1, 0], [0, 1]]})",
                              R"({"parameters": ["kx"], "matrix": [[1]]})",
                              R"({"parameters": ["ku", "kv"], "matrix": [[1, 0.5], [0, 1]]})",
                              R"({"parameters": ["ku"], "matrix": [[-1]]})",
                              R"({"parameters": ["ku", "kv"], "matrix": [[1, 0]]})"}) {
    nlohmann::json broken = *doc;
    broken["covariance"] = nlohmann::json::parse(bad_cov);
    std::ofstream(dir_ / "bad.json") << broken.dump();
    auto r = ReadCalibration(dir_ / "bad.json");
    ASSERT_FALSE(r.ok()) << bad_cov;
    EXPECT_NE(r.error().message.find("$.covariance."), std::string::npos) << r.error().message;
  }

  // Without kinematics (an outside tool's file, or one from before the axes
  // model): the ideal kinematics. A bad one names its path.
  nlohmann::json old = *doc;
  old.erase("kinematics");
  std::ofstream(dir_ / "old.json") << old.dump();
  auto ideal = ReadCalibration(dir_ / "old.json");
  ASSERT_TRUE(ideal.ok()) << ideal.error().message;
  EXPECT_EQ(ideal->solution.calibration.kinematics.model, KinematicsModel::kIdeal);
  old["kinematics"] = {{"model", "axes"}, {"axis_skew_deg", 0.1}};
  std::ofstream(dir_ / "bad.json") << old.dump();
  auto bad = ReadCalibration(dir_ / "bad.json");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message.find("$.kinematics.axis_offset_m: missing"), std::string::npos)
      << bad.error().message;
  old["kinematics"] = {{"model", "wobbly"}};
  std::ofstream(dir_ / "bad.json") << old.dump();
  bad = ReadCalibration(dir_ / "bad.json");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message.find("$.kinematics.model: expected \"ideal\" or \"axes\""),
            std::string::npos)
      << bad.error().message;
}

// A hand-edited calibration.json with values no camera has is refused,
// naming the member, before they reach a projection (ku 1e308 made `point`
// predict a pixel at 1e302).
TEST_F(Files, ACalibrationWithImpossibleValuesOrTooLargeIsRefused) {
  const sim::Scenario sc = sim::PaperScenario();
  auto sol = Solve(sim::Observe(sc, 0.1, 7), {});
  ASSERT_TRUE(sol.ok());
  const CalibrationFile good{NowIso8601(), sc.scene.image_size, *sol, "sessions/x"};
  using nlohmann::json;
  const json doc = json::parse(CalibrationToJson(good));
  const std::string f = (dir_ / "c.json").string();
  auto error_of = [&](const json& d) {
    Write("c.json", d.dump());
    auto r = ReadCalibration(dir_ / "c.json");
    return r.ok() ? std::string("(read fine)") : r.error().message;
  };
  EXPECT_EQ(error_of(doc), "(read fine)");
  struct Edit {
    json::json_pointer member;
    json value;
    std::string expected;
  };
  const Edit cases[] = {
      {json::json_pointer("/intrinsics/ku"), 1e308,
       "$.intrinsics.ku: expected a number from 1 to 1000000"},
      {json::json_pointer("/intrinsics/kv"), 0, "$.intrinsics.kv: expected a number from 1"},
      {json::json_pointer("/intrinsics/u0"), 1e9, "$.intrinsics.u0: expected a number from"},
      {json::json_pointer("/intrinsics/v0"), 5000, "$.intrinsics.v0: 5000 is more than an image's"},
      {json::json_pointer("/intrinsics/distortion/4"), -1e300,
       "$.intrinsics.distortion[4]: expected a number from"},
      {json::json_pointer("/rms_px"), -1, "$.rms_px: expected a number from 0 to"},
      {json::json_pointer("/created"), "yesterday", "$.created: expected a UTC time"},
      {json::json_pointer("/created"), 5, "$.created: expected a string"},
      {json::json_pointer("/camera/lens/focus"), "near", "$.camera.lens.focus: expected a number"},
      {json::json_pointer("/camera/lens/focs"), 30, "$.camera.lens.focs: unknown member"},
      {json::json_pointer("/camera"), 1, "$.camera: expected an object"},
  };
  for (const Edit& c : cases) {
    json d = doc;
    d[c.member] = c.value;
    EXPECT_NE(error_of(d).find(f + ": " + c.expected), std::string::npos)
        << c.member << ": " << error_of(d);
  }
  // 20 MB of padding: refused by its size before it is parsed.
  json big = doc;
  big["padding"] = std::string(20 << 20, 'x');
  EXPECT_NE(error_of(big).find("more than the 1048576 allowed"), std::string::npos);
}

TEST_F(Files, AtomicWriteLeavesNoTemporaryAndFailsClearly) {
  ASSERT_TRUE(WriteFileAtomically(dir_ / "a.json", "one").ok());
  ASSERT_TRUE(WriteFileAtomically(dir_ / "a.json", "two").ok());
  std::ifstream in(dir_ / "a.json");
  std::string text;
  in >> text;
  EXPECT_EQ(text, "two");
  size_t files = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir_)) ++files;
  EXPECT_EQ(files, 1u);
  auto st = WriteFileAtomically(dir_ / "no-such-dir" / "a.json", "x");
  ASSERT_FALSE(st.ok());
  EXPECT_EQ(st.error().code, ErrorCode::kIo);
  EXPECT_NE(st.error().message.find("no-such-dir"), std::string::npos);
}

}  // namespace
}  // namespace pthead::calib
