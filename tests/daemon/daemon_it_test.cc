// ptheadd end to end: started on the simulated head in a temporary folder,
// driven over its socket.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <grp.h>
#include <netinet/in.h>
#include <sched.h>
#include <sys/mount.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>

#include <cstdlib>
#include <cstring>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <set>

#include "pthead/calib/detect.h"
#include "pthead/calib/files.h"
#include "pthead/calib/images.h"
#include "pthead/calib/problem.h"
#include "pthead/harness/daemon.h"
#include "pthead/image/file.h"
#include "test_support.h"

namespace pthead::test {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

// The result of a call that must succeed.
json Result(RpcClient& client, const std::string& method, const json& params = json::object()) {
  json r = client.Call(method, params);
  EXPECT_TRUE(r.contains("result")) << method << " " << params.dump() << ": " << r.dump();
  return r.value("result", json());
}

// The error code of a call that must fail.
// A file's whole text ("" when it cannot be read).
std::string ReadText(const std::filesystem::path& file) {
  std::ifstream in(file);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

int ErrorCode(RpcClient& client, const std::string& method, const json& params = json::object()) {
  json r = client.Call(method, params);
  EXPECT_TRUE(r.contains("error")) << method << ": " << r.dump();
  return r.contains("error") ? r["error"]["code"].get<int>() : 0;
}

// A small tmpfs at `dir`, in a mount namespace of this test's own that the
// daemons it starts share: a disk that can fill up or turn read-only.
class SmallDisk {
 public:
  SmallDisk(fs::path dir, int mib)
      : dir_(std::move(dir)), options_("size=" + std::to_string(mib) + "m") {
    fs::create_directories(dir_);
    if (::unshare(CLONE_NEWNS) != 0 ||
        ::mount(nullptr, "/", nullptr, MS_REC | MS_PRIVATE, nullptr) != 0 ||
        ::mount("tmpfs", dir_.c_str(), "tmpfs", 0, options_.c_str()) != 0) {
      why_not_ = std::string("cannot mount a tmpfs in a mount namespace (") + std::strerror(errno) +
                 "): this test needs CAP_SYS_ADMIN";
      return;
    }
    mounted_ = true;
  }
  ~SmallDisk() {
    if (mounted_) ::umount2(dir_.c_str(), MNT_DETACH);
  }
  [[nodiscard]] const std::string& why_not() const { return why_not_; }

  // Fills it to the last byte with the file `filler`.
  void Fill() const {
    const int fd =
        ::open((dir_ / "filler").c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    ASSERT_GE(fd, 0);
    const std::string chunk(1 << 20, 'x');
    for (size_t size = chunk.size(); size > 0; size /= 2) {
      while (::write(fd, chunk.data(), size) == static_cast<ssize_t>(size)) {
      }
    }
    ::close(fd);
  }
  void Unfill() const { fs::remove(dir_ / "filler"); }
  [[nodiscard]] bool ReadOnly(bool read_only) const {
    const unsigned long flags = MS_REMOUNT | (read_only ? MS_RDONLY : 0);
    return ::mount("tmpfs", dir_.c_str(), "tmpfs", flags, options_.c_str()) == 0;
  }

 private:
  fs::path dir_;
  std::string options_, why_not_;
  bool mounted_ = false;
};

// ptheadd from this build, on a config; the test fails if it does not serve.
class TestDaemon : public Daemon {
 public:
  TestDaemon(const std::filesystem::path& dir, const json& config)
      : Daemon(dir, config, std::string(PTHEAD_BIN_DIR) + "/ptheadd") {
    EXPECT_EQ(error(), "");
  }
  // A failed test shows the end of the daemon's log (its folder goes).
  ~TestDaemon() {
    if (!::testing::Test::HasFailure()) return;
    (void)Terminate();
    const std::string log = Log();
    std::cout << "--- the end of ptheadd's log:\n"
              << log.substr(log.size() > 6000 ? log.size() - 6000 : 0) << "\n";
  }
};

class DaemonTest : public TempDirTest {
 protected:
  json Config() { return FastSimConfig(dir_, PTHEAD_SOURCE_DIR); }
  // The serial driver on the simulated firmware the daemon serves at `link`.
  json SerialConfig(const std::string& link, int reply_timeout_ms) {
    json c = Config();
    c["pan_tilt"] = {
        {"driver", "serial"}, {"device", link}, {"reply_timeout_ms", reply_timeout_ms}};
    c["sim"]["serve_ptu"] = link;
    return c;
  }

  // The simulated head at 640 x 480 (ku 700) in the near surroundings,
  // with the drawings' start for a scene calibration.
  json SceneConfig() {
    json config = Config();
    config["sim"]["image_size"] = {640, 480};
    config["sim"]["intrinsics"] = {{"ku", 700}, {"kv", 700}, {"u0", 320}, {"v0", 240}};
    config["sim"]["render"]["supersampling"] = 2;
    config["sim"]["scene"] = {{"surroundings", "near"}, {"seed", 4}};
    config["calibration"]["scene"] = {{"focal_px", 690}, {"offset_m", {0.0, -0.05, 0.03}}};
    return config;
  }

  // Runs a calibration (or another job) on `client` (subscribed to jobs) and
  // returns its last event, waiting at most `wait` for it. A job's end event
  // has a `state` (a failed one an `error` too); a refused call's reply has
  // only the `error`.
  static json RunJob(RpcClient& client, const json& params = json::object(),
                     const std::string& method = "calibrate",
                     std::chrono::milliseconds wait = std::chrono::seconds(60)) {
    const json end = pthead::test::RunJobToEnd(client, params, wait, method);
    EXPECT_TRUE(end.contains("state"))
        << method << " " << params.dump() << " was refused or did not end: " << end.dump();
    return end;
  }
  // A scene job's wait: its SIFT features and solve take some 30 s here and
  // minutes under AddressSanitizer (one minute was not enough there).
  static constexpr std::chrono::minutes kSceneJobWait{8};
  static json RunSceneJob(RpcClient& client, const json& params,
                          const std::string& method = "calibrate") {
    return RunJob(client, params, method, kSceneJobWait);
  }

  // |estimate - truth| within three reported sigmas.
  static void ExpectWithin3Sigma(const std::string& what, double estimate, double truth,
                                 double sigma) {
    EXPECT_GT(sigma, 0) << what;
    EXPECT_LE(std::abs(estimate - truth), 3 * sigma)
        << what << ": " << estimate << " vs truth " << truth << " (sigma " << sigma << ")";
  }

  // The sim's truth (config/sim-head.json); `truth_t` is camera_from_robot's
  // translation in the frames of the calibration's kinematics.
  static void ExpectGroundTruth(const json& c, std::array<double, 3> truth_t = {0.0, 0.05, -0.03}) {
    const json& in = c["intrinsics"];
    const json& sd = c["stddev"];
    ExpectWithin3Sigma("ku", in["ku"], 1400, sd["ku"]);
    ExpectWithin3Sigma("kv", in["kv"], 1400, sd["kv"]);
    ExpectWithin3Sigma("u0", in["u0"], 640, sd["u0"]);
    ExpectWithin3Sigma("v0", in["v0"], 480, sd["v0"]);
    for (size_t i = 0; i < 3; ++i) {
      ExpectWithin3Sigma("camera_from_robot t[" + std::to_string(i) + "]",
                         c["camera_from_robot"]["t"][i], truth_t[i],
                         sd["camera_from_robot"]["translation_m"][i]);
    }
  }
};

TEST_F(DaemonTest, CalibratesTheSimulatedHeadToItsGroundTruth) {
  TestDaemon daemon(dir_, Config());
  RpcClient client(daemon.socket());
  ASSERT_TRUE(client.connected());
  json status = Result(client, "status");
  EXPECT_EQ(status["state"], "idle");
  EXPECT_EQ(status["calibration"]["present"], false);
  for (const char* key : {"state", "pan_steps", "tilt_steps", "pan_deg", "tilt_deg", "moving",
                          "camera", "calibration", "job", "version"}) {
    EXPECT_TRUE(status.contains(key)) << key;
  }
  EXPECT_EQ(ErrorCode(client, "calibration.get"), protocol::kNotFound);
  EXPECT_EQ(ErrorCode(client, "calibration.report"), protocol::kNotFound);

  Result(client, "subscribe", {{"topics", {"job", "position"}}});
  const json end = RunJob(client);
  ASSERT_EQ(end["state"], "done") << end.dump(2) << daemon.Log();
  ExpectGroundTruth(end["result"]);
  EXPECT_LT(end["result"]["rms_px"].get<double>(), 0.2);

  // Progress: every step in order, each named.
  std::vector<int> steps;
  for (const json& e : client.seen()) {
    if (e["topic"] == "job" && e["state"] == "running") steps.push_back(e["step"]["index"]);
  }
  ASSERT_EQ(steps.size(), 8u);
  for (int k = 0; k < 8; ++k) EXPECT_EQ(steps[static_cast<size_t>(k)], k + 1);
  bool saw_motion = false;
  for (const json& e : client.seen())
    saw_motion = saw_motion || (e["topic"] == "position" && e["moving"] == true);
  EXPECT_TRUE(saw_motion);

  // The session and the calibration are on disk, the head back at the start.
  const fs::path session = end["result"]["session_path"].get<std::string>();
  EXPECT_TRUE(fs::exists(session / "session.json"));
  for (int k = 0; k < 3; ++k)
    EXPECT_TRUE(fs::exists(session / ("view-" + std::to_string(k) + ".png")));
  EXPECT_TRUE(fs::exists(dir_ / "state" / "calibration.json"));
  const json current = Result(client, "calibration.get");
  EXPECT_EQ(current["created"], end["result"]["created"]);
  // Its report, beside the session.
  const fs::path report = end["result"]["report_path"].get<std::string>();
  EXPECT_EQ(report, session / "report" / "index.html");
  EXPECT_TRUE(fs::exists(report));
  for (const char* file : {"view-0.png", "view-2.png", "residuals.svg", "rms.svg"}) {
    EXPECT_TRUE(fs::exists(session / "report" / file)) << file;
  }
  EXPECT_EQ(Result(client, "calibration.report")["path"], report.string());
  status = Result(client, "status");
  EXPECT_EQ(status["pan_steps"], 0);
  EXPECT_EQ(status["tilt_steps"], 0);
  EXPECT_EQ(status["calibration"]["present"], true);
  EXPECT_EQ(status["job"], nullptr);
  EXPECT_EQ(daemon.Terminate(), 0);
}

// A head built to a tolerance (issue 14): the tilt axis skewed 0.3 degrees
// and passing 10 mm from the pan axis, 20 mm along it (which no image shows:
// in the axes model's frames the camera sits 20 mm further along y). The
// default, ideal, kinematics says the axes are not ideal; the axes
// kinematics finds the skew and offset.
TEST_F(DaemonTest, CalibratesAHeadBuiltToATolerance) {
  json config = Config();
  config["sim"]["pan_tilt"] = {{"axis_skew_deg", 0.3}, {"tilt_axis_offset_m", {0, 0.02, 0.01}}};
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  Result(client, "subscribe", {{"topics", {"job"}}});
  const json ideal = RunJob(client);
  ASSERT_EQ(ideal["state"], "done") << ideal.dump(2);
  EXPECT_EQ(ideal["result"]["kinematics"]["model"], "ideal");
  EXPECT_NE(ideal["result"]["warnings"].dump().find("the pan-tilt axes are not ideal"),
            std::string::npos)
      << ideal["result"]["warnings"].dump();

  const json end = RunJob(client, {{"kinematics", "axes"}});
  ASSERT_EQ(end["state"], "done") << end.dump(2) << daemon.Log();
  const json& c = end["result"];
  ExpectGroundTruth(c, {0.0, 0.07, -0.03});
  ASSERT_EQ(c["kinematics"]["model"], "axes") << c.dump();
  ExpectWithin3Sigma("axis_skew_deg", c["kinematics"]["axis_skew_deg"], 0.3,
                     c["stddev"]["kinematics"]["axis_skew_deg"]);
  ExpectWithin3Sigma("axis_offset_m", c["kinematics"]["axis_offset_m"], 0.01,
                     c["stddev"]["kinematics"]["axis_offset_m"]);
  EXPECT_TRUE(c["warnings"].empty()) << c["warnings"].dump();
  EXPECT_EQ(Result(client, "calibration.get")["kinematics"], c["kinematics"]);
  const json bad = client.Call("calibrate", {{"kinematics", "real"}});
  EXPECT_EQ(bad["error"]["code"], protocol::kInvalidParams) << bad.dump();
  EXPECT_NE(bad["error"]["message"].get<std::string>().find("\"ideal\" or \"axes\""),
            std::string::npos);
}

// Verification on new views (issue 15): a good calibration verifies ok on 4
// planned views, each seeing the whole chart, and the session is saved with
// its verification; one solved with a wrong step size, or with the camera
// moved on its mount since, is worse than expected.
TEST_F(DaemonTest, VerifiesAGoodCalibrationAndFlagsAWrongStepOrAMovedCamera) {
  json config = Config();
  fs::path good_session;
  {
    TestDaemon daemon(dir_, config);
    RpcClient client(daemon.socket());
    EXPECT_EQ(ErrorCode(client, "verify"), protocol::kNotFound);
    Result(client, "subscribe", {{"topics", {"job"}}});
    const json calibrated = RunJob(client);
    ASSERT_EQ(calibrated["state"], "done") << calibrated.dump(2);
    good_session = calibrated["result"]["session_path"].get<std::string>();
    for (const json& bad :
         {json{{"views", 2}}, json{{"views", 33}}, json{{"tolerance", 0.5}}, json{{"view", 4}}}) {
      EXPECT_EQ(ErrorCode(client, "verify", bad), protocol::kInvalidParams) << bad.dump();
    }
    const json end = RunJob(client, {{"views", 4}}, "verify");
    ASSERT_EQ(end["state"], "done") << end.dump(2) << daemon.Log();
    EXPECT_EQ(end["kind"], "verify");
    const json& v = end["result"];
    EXPECT_EQ(v["verdict"], "ok") << v.dump(2);
    EXPECT_LT(v["factor"].get<double>(), 1.5);
    EXPECT_GT(v["expected_rms_px"].get<double>(), 0);
    ASSERT_EQ(v["views"].size(), 4u);
    const fs::path session = v["session_path"].get<std::string>();
    EXPECT_TRUE(fs::exists(session / "verification.json"));
    EXPECT_EQ(v["report_path"], (session / "report" / "index.html").string());
    EXPECT_TRUE(fs::exists(session / "report" / "view-3.png"));
    for (const json& view : v["views"]) {
      EXPECT_EQ(view["points"], 54);
      EXPECT_TRUE(fs::exists(session / view["image"].get<std::string>()));
      // Away from the calibration's views (0 to 5 degrees).
      EXPECT_GT(
          std::hypot(view["pan_deg"].get<double>() - 2.5, view["tilt_deg"].get<double>() - 2.5),
          4.0)
          << view.dump();
    }
    std::cout << "good: rms " << v["rms_px"] << " px, expected " << v["expected_rms_px"]
              << ", factor " << v["factor"] << std::endl;
    const json status = Result(client, "status");
    EXPECT_EQ(status["pan_steps"], 0);
    EXPECT_EQ(status["tilt_steps"], 0);
    EXPECT_EQ(daemon.Terminate(), 0);
  }
  const fs::path current = dir_ / "state" / "calibration.json";
  const fs::path good = dir_ / "good-calibration.json";
  fs::copy_file(current, good);

  // Solved from the same session as if each step were 5% larger.
  auto session = calib::ReadSession(good_session / "session.json");
  ASSERT_TRUE(session.ok());
  session->pan_step_deg *= 1.05;
  session->tilt_step_deg *= 1.05;
  auto problem = calib::BuildProblem(*session, good_session);
  ASSERT_TRUE(problem.ok()) << problem.error().message;
  auto wrong = calib::Solve(*problem, {});
  ASSERT_TRUE(wrong.ok());
  ASSERT_TRUE(
      calib::WriteCalibration(
          {pthead::NowIso8601(), session->image_size, *wrong, good_session.string()}, current)
          .ok());
  auto verify_once = [&](const json& with) {
    TestDaemon daemon(dir_, with);
    RpcClient client(daemon.socket());
    Result(client, "subscribe", {{"topics", {"job"}}});
    const json end = RunJob(client, json::object(), "verify");
    EXPECT_EQ(end["state"], "done") << end.dump(2) << daemon.Log();
    EXPECT_EQ(daemon.Terminate(), 0);
    return end["result"];
  };
  const json stepped = verify_once(config);
  EXPECT_EQ(stepped["verdict"], "worse_than_expected") << stepped.dump(2);
  std::cout << "wrong step: rms " << stepped["rms_px"] << " px, factor " << stepped["factor"]
            << std::endl;

  // The good calibration, and the camera turned 0.1 degrees on its mount.
  fs::copy_file(good, current, fs::copy_options::overwrite_existing);
  json moved = config;
  moved["sim"]["camera_from_robot"] = {
      {"R",
       {{1, 0, 0},
        {0, std::cos(0.1 * M_PI / 180), -std::sin(0.1 * M_PI / 180)},
        {0, std::sin(0.1 * M_PI / 180), std::cos(0.1 * M_PI / 180)}}},
      {"t", {0.0, 0.05, -0.03}}};
  const json knocked = verify_once(moved);
  EXPECT_EQ(knocked["verdict"], "worse_than_expected") << knocked.dump(2);
  std::cout << "moved camera: rms " << knocked["rms_px"] << " px, factor " << knocked["factor"]
            << std::endl;
}

// Averaged frames (issue 16): four frames a view, their corners averaged,
// shrink the sigmas (the sensor noise is fresh in every frame; 0.52 times
// here, not 0.5, docs/calibration.md: the detector's own error in a rendered
// corner is the same in every frame and does not average out); a verification of
// that calibration averages as many.
TEST_F(DaemonTest, FourFramesAViewHalveTheSigmas) {
  TestDaemon daemon(dir_, Config());
  RpcClient client(daemon.socket());
  Result(client, "subscribe", {{"topics", {"job"}}});
  EXPECT_EQ(ErrorCode(client, "calibrate", {{"frames_per_view", 0}}), protocol::kInvalidParams);
  const json one = RunJob(client);
  ASSERT_EQ(one["state"], "done") << one.dump(2);
  const json four = RunJob(client, {{"frames_per_view", 4}});
  ASSERT_EQ(four["state"], "done") << four.dump(2);
  EXPECT_EQ(one["result"]["frames_per_view"], 1);
  EXPECT_EQ(four["result"]["frames_per_view"], 4);
  // The session says so, and an offline re-solve of it (its points, each
  // the mean of four frames) keeps it, and the daemon's sigmas.
  const fs::path session = four["result"]["session_path"].get<std::string>();
  EXPECT_EQ(json::parse(std::ifstream(session / "session.json"))["frames_per_view"], 4);
  const fs::path resolved = dir_ / "resolved.json";
  ASSERT_EQ(std::system((std::string(PTHEAD_BIN_DIR) + "/pthead-calibrate solve " +
                         session.string() + " --output " + resolved.string() + " > /dev/null")
                            .c_str()),
            0);
  const json offline = json::parse(std::ifstream(resolved));
  EXPECT_EQ(offline["frames_per_view"], 4);
  EXPECT_NEAR(offline["stddev"]["ku"].get<double>(), four["result"]["stddev"]["ku"].get<double>(),
              0.05 * four["result"]["stddev"]["ku"].get<double>());
  auto ratio = [&](const std::function<double(const json&)>& of) {
    return of(four["result"]["stddev"]) / of(one["result"]["stddev"]);
  };
  const double ku = ratio([](const json& sd) { return sd["ku"].get<double>(); });
  const double t = ratio([](const json& sd) {
    const json& v = sd["camera_from_robot"]["translation_m"];
    return std::hypot(v[0].get<double>(), v[1].get<double>(), v[2].get<double>());
  });
  std::cout << "four frames against one: sigma ku x" << ku << ", hand-eye translation x" << t
            << "; " << one["result"]["seconds"] << " s against " << four["result"]["seconds"]
            << " s" << std::endl;
  for (double r : {ku, t}) {
    EXPECT_GT(r, 0.4);  // no better than the square root of four
    EXPECT_LT(r, 0.75);
  }
  const json verified = RunJob(client, json::object(), "verify");
  ASSERT_EQ(verified["state"], "done") << verified.dump(2);
  EXPECT_EQ(verified["result"]["verdict"], "ok") << verified["result"].dump(2);
}

// Planned views (issue 16): without a calibration, calibration.plan runs the
// paper's sequence for an estimate, then predicts both sequences; a planned
// calibration then lands on the truth with sigmas as predicted and far
// smaller than the paper's.
TEST_F(DaemonTest, PlansViewsPredictsTheirAccuracyAndCalibratesOnThem) {
  TestDaemon daemon(dir_, Config());
  RpcClient client(daemon.socket());
  Result(client, "subscribe", {{"topics", {"job"}}});
  EXPECT_EQ(ErrorCode(client, "calibration.plan", {{"views", 2}}), protocol::kInvalidParams);
  EXPECT_EQ(ErrorCode(client, "calibration.plan", {{"objective", "speed"}}),
            protocol::kInvalidParams);
  EXPECT_EQ(ErrorCode(client, "calibrate", {{"views", 4}}), protocol::kInvalidParams);
  EXPECT_EQ(ErrorCode(client, "calibrate", {{"motions", "best"}}), protocol::kInvalidParams);

  const json plan = Result(client, "calibration.plan", {{"views", 6}});
  ASSERT_TRUE(plan.contains("motions")) << plan.dump(2);
  EXPECT_EQ(plan["estimate"]["paper_sequence_run"], true);
  EXPECT_EQ(plan["views"], 6);
  EXPECT_EQ(plan["motions"].size(), 5u);
  EXPECT_EQ(plan["paper"]["views"], 3);
  EXPECT_GT(plan["predicted_seconds"].get<double>(), 0);
  EXPECT_GT(plan["frame_period_s"].get<double>(), 0);
  const double paper_ku = plan["paper"]["predicted_stddev"]["ku"];
  const double planned_ku = plan["predicted_stddev"]["ku"];
  EXPECT_LT(planned_ku, paper_ku / 10) << plan.dump(2);
  // The paper's sequence left a calibration: the next plan starts from it.
  EXPECT_EQ(Result(client, "status")["calibration"]["present"], true);
  const json again = Result(client, "calibration.plan", {{"views", 6}, {"max_seconds", 600}});
  EXPECT_EQ(again["estimate"]["paper_sequence_run"], false);
  // The paper's run measured its work after the last frame, for both plans.
  EXPECT_GT(plan["finish_seconds_per_view"].get<double>(), 0);
  EXPECT_GE(plan["predicted_seconds"].get<double>(), plan["motion_seconds"].get<double>());
  EXPECT_GE(again["predicted_seconds"].get<double>(), again["motion_seconds"].get<double>());

  const json end = RunJob(client, {{"motions", "planned"}, {"views", 6}});
  ASSERT_EQ(end["state"], "done") << end.dump(2);
  const json& r = end["result"];
  ExpectGroundTruth(r);
  ASSERT_TRUE(r.contains("predicted_stddev"));
  EXPECT_EQ(r["plan"]["views"], 6);
  const double achieved_ku = r["stddev"]["ku"];
  const double predicted_ku = r["predicted_stddev"]["ku"];
  std::cout << "paper's sequence: sigma ku " << paper_ku
            << " px predicted; planned 6 views: " << predicted_ku << " predicted, " << achieved_ku
            << " reported; " << r["seconds"] << " s against " << r["predicted_seconds"]
            << " s predicted (at the unit's speeds, which time_scale 4 quickens)" << std::endl;
  EXPECT_NEAR(achieved_ku / predicted_ku, 1.0, 0.5);
  // Its halves (views 0, 2, 4 and 1, 3, 5) solved apart agree.
  ASSERT_TRUE(r["halves"].is_object()) << r.dump(2);
  EXPECT_EQ(r["halves"]["verdict"], "consistent") << r["halves"].dump(2);
  EXPECT_GT(r["halves"]["factor"].get<double>(), 0);
  EXPECT_EQ(r["halves"]["views"], "even and odd");
  EXPECT_FALSE(r["halves"]["projection"].contains("difference"));
  // The prediction is kept in calibration.json, and read back whole.
  EXPECT_EQ(Result(client, "calibration.get")["predicted_stddev"], r["predicted_stddev"]);
  EXPECT_EQ(Result(client, "calibration.get")["halves"], r["halves"]);
  const fs::path session = r["session_path"].get<std::string>();
  EXPECT_TRUE(fs::exists(session / "view-5.png"));
  EXPECT_EQ(daemon.Terminate(), 0);
}

// max_seconds bounds a planned calibration, its planning too, even in the
// first plan after a start, before the daemon knows how long planning takes.
TEST_F(DaemonTest, TheFirstBoundedPlanAfterAStartCountsItsPlanning) {
  const json config = Config();
  double planning = 0, unbounded = 0;
  {
    TestDaemon daemon(dir_, config);
    RpcClient client(daemon.socket());
    Result(client, "subscribe", {{"topics", {"job"}}});
    ASSERT_EQ(RunJob(client)["state"], "done");
    const json plan = Result(client, "calibration.plan", {{"views", 8}});
    planning = plan["planning_seconds"];
    unbounded = plan["predicted_seconds"];
    EXPECT_EQ(daemon.Terminate(), 0);
  }
  TestDaemon again(dir_, config);
  RpcClient client(again.socket());
  // Short of the unbounded plan's time, so that the plan is cut to fit
  // (unless planning is slow, as under a sanitizer).
  const double bound = 0.7 * unbounded + 4 * planning;
  const json plan = Result(client, "calibration.plan", {{"views", 8}, {"max_seconds", bound}});
  const double predicted = plan["predicted_seconds"];
  const double took = plan["planning_seconds"];
  std::cout << "within " << bound << " s: " << plan["views"] << " views, " << predicted
            << " s predicted, " << took << " s planning (" << planning << " s unbounded)"
            << std::endl;
  // Within a quarter of a planning's time: one plan takes longer than the
  // last by as much, on a busy machine.
  EXPECT_LE(predicted + took, bound + 0.25 * took);
  EXPECT_EQ(again.Terminate(), 0);
}

// Within max_seconds the plan chooses the frames a view as well as the
// views (issue 16): the noise fresh in every frame is measured on four
// frames where the head is, the rest of the calibration's noise is taken to
// repeat; frames_per_view in the call fixes them instead. The run takes as
// many frames a view as planned and lands on the truth.
TEST_F(DaemonTest, ABoundedPlanChoosesItsFramesAView) {
  TestDaemon daemon(dir_, Config());
  RpcClient client(daemon.socket());
  Result(client, "subscribe", {{"topics", {"job"}}});
  ASSERT_EQ(RunJob(client)["state"], "done");
  const json free = Result(client, "calibration.plan", {{"views", 8}});
  EXPECT_EQ(free["frames_per_view"], 1);
  EXPECT_TRUE(free["image_noise"].is_null());
  // A first plan that chooses its frames measures the noise and tells how
  // long such planning takes (longer than with the frames given, and far
  // longer under a sanitizer); then within 3 times the paper's time.
  const json warm = Result(client, "calibration.plan", {{"views", 8}, {"max_seconds", 600}});
  EXPECT_TRUE(warm["image_noise"].is_object()) << warm.dump(2);
  const double paper_s = free["paper"]["predicted_seconds"];
  const double bound = 3 * paper_s + warm["planning_seconds"].get<double>();
  const json plan = Result(client, "calibration.plan", {{"views", 8}, {"max_seconds", bound}});
  ASSERT_TRUE(plan["image_noise"].is_object()) << plan.dump(2);
  const int frames = plan["frames_per_view"];
  const double fresh = plan["image_noise"]["fresh_px"];
  const double repeating = plan["image_noise"]["repeating_px"];
  const double one = plan["paper"]["image_sigma_px"];
  std::cout << "within " << bound << " s: " << plan["views"] << " views of " << frames
            << " frames; noise " << one << " px a frame, " << fresh << " px of it fresh, "
            << repeating << " px repeating" << std::endl;
  EXPECT_GT(frames, 1);
  EXPECT_LE(frames, 4);
  EXPECT_EQ(plan["paper"]["frames_per_view"], 1);
  // The rest of the calibration's noise repeats (none, should the fresh
  // part measure as much).
  EXPECT_GT(fresh, 0.5 * one);
  EXPECT_LE(fresh, one);
  EXPECT_NEAR(plan["image_sigma_px"].get<double>(),
              std::sqrt(fresh * fresh / frames + repeating * repeating), 1e-9);
  EXPECT_LE(plan["predicted_seconds"].get<double>() + plan["planning_seconds"].get<double>(),
            bound + 0.25 * plan["planning_seconds"].get<double>());
  // Fixed by the call.
  const json fixed = Result(client, "calibration.plan",
                            {{"views", 8}, {"max_seconds", bound}, {"frames_per_view", 1}});
  EXPECT_EQ(fixed["frames_per_view"], 1);
  EXPECT_TRUE(fixed["image_noise"].is_null());
  EXPECT_LT(plan["predicted_stddev"]["ku"].get<double>(),
            fixed["predicted_stddev"]["ku"].get<double>());
  EXPECT_EQ(ErrorCode(client, "calibration.plan", {{"frames_per_view", 0}}),
            protocol::kInvalidParams);

  // The run that follows a plan from the same start runs the plan shown,
  // not another made with a budget less the time planning took.
  const json shown = Result(client, "calibration.plan", {{"views", 8}, {"max_seconds", bound}});
  const json end = RunJob(client, {{"motions", "planned"}, {"views", 8}, {"max_seconds", bound}});
  ASSERT_EQ(end["state"], "done") << end.dump(2);
  const json& r = end["result"];
  ExpectGroundTruth(r);
  EXPECT_EQ(r["predicted_stddev"], shown["predicted_stddev"]);
  EXPECT_EQ(r["predicted_seconds"], shown["predicted_seconds"]);
  EXPECT_EQ(r["frames_per_view"], shown["frames_per_view"]);
  EXPECT_EQ(r["frames_per_view"], r["plan"]["frames_per_view"]);
  EXPECT_GT(r["frames_per_view"].get<int>(), 1);
  const fs::path session = r["session_path"].get<std::string>();
  EXPECT_EQ(json::parse(std::ifstream(session / "session.json"))["frames_per_view"],
            r["frames_per_view"]);
  EXPECT_NEAR(r["stddev"]["ku"].get<double>() / r["predicted_stddev"]["ku"].get<double>(), 1.0,
              0.5);
  EXPECT_EQ(daemon.Terminate(), 0);
}

// A plan is only as good as its estimate: from a calibration whose focal
// length is 8% short, the planned views near the edges put the chart
// nearer the image's edge than the plan allows, and the job fails naming
// the view, keeping the calibration it planned from.
TEST_F(DaemonTest, APlannedViewWhoseChartComesTooNearTheEdgeFailsTheRun) {
  {
    TestDaemon daemon(dir_, Config());
    RpcClient client(daemon.socket());
    Result(client, "subscribe", {{"topics", {"job"}}});
    ASSERT_EQ(RunJob(client)["state"], "done");
    EXPECT_EQ(daemon.Terminate(), 0);
  }
  const fs::path file = dir_ / "state" / "calibration.json";
  json c = json::parse(std::ifstream(file));
  for (const char* k : {"ku", "kv"}) c["intrinsics"][k] = 0.92 * c["intrinsics"][k].get<double>();
  std::ofstream(file) << c.dump();
  TestDaemon daemon(dir_, Config());
  RpcClient client(daemon.socket());
  Result(client, "subscribe", {{"topics", {"job"}}});
  const json end = RunJob(client, {{"motions", "planned"}, {"views", 8}});
  ASSERT_EQ(end["state"], "failed") << end.dump(2);
  const std::string message = end["error"]["message"];
  std::cout << message << std::endl;
  EXPECT_NE(message.find(" the image's edge, and a planned view must keep it at least 10 px "
                         "inside: the estimate the plan came from is off"),
            std::string::npos)
      << message;
  EXPECT_EQ(Result(client, "calibration.get")["created"], c["created"]);
  EXPECT_EQ(daemon.Terminate(), 0);
}

// Backlash (issue 16): a geared unit loses 20 steps at each reversal. Planned
// views approached from below on both axes calibrate to the truth; the same
// views reached by straight moves (sequence.approach false) do not.
TEST_F(DaemonTest, ApproachingEveryViewFromBelowCancelsBacklash) {
  json config = Config();
  config["sim"]["pan_tilt"] = {{"backlash_steps", 20}};
  // The worst error of ku, kv, u0, v0 and the hand-eye translation, in sigmas.
  auto worst_sigmas = [](const json& c) {
    const json& in = c["intrinsics"];
    const json& sd = c["stddev"];
    double worst = 0;
    const std::array<std::pair<const char*, double>, 4> k = {
        {{"ku", 1400}, {"kv", 1400}, {"u0", 640}, {"v0", 480}}};
    for (const auto& [key, truth] : k) {
      worst = std::max(worst, std::abs(in[key].get<double>() - truth) / sd[key].get<double>());
    }
    const std::array<double, 3> t = {0.0, 0.05, -0.03};
    for (size_t i = 0; i < 3; ++i) {
      worst = std::max(worst, std::abs(c["camera_from_robot"]["t"][i].get<double>() - t[i]) /
                                  sd["camera_from_robot"]["translation_m"][i].get<double>());
    }
    return worst;
  };
  double with = 0, without = 0;
  {
    TestDaemon daemon(dir_, config);
    RpcClient client(daemon.socket());
    Result(client, "subscribe", {{"topics", {"job"}}});
    const json end = RunJob(client, {{"motions", "planned"}, {"views", 6}});
    ASSERT_EQ(end["state"], "done") << end.dump(2);
    ExpectGroundTruth(end["result"]);
    with = worst_sigmas(end["result"]);
    EXPECT_EQ(daemon.Terminate(), 0);
  }
  config["sequence"]["approach"] = false;
  {
    TestDaemon daemon(dir_, config);
    RpcClient client(daemon.socket());
    Result(client, "subscribe", {{"topics", {"job"}}});
    const json end = RunJob(client, {{"motions", "planned"}, {"views", 6}});
    ASSERT_EQ(end["state"], "done") << end.dump(2);
    without = worst_sigmas(end["result"]);
    EXPECT_EQ(daemon.Terminate(), 0);
  }
  std::cout << "backlash 20 steps, 6 planned views: the worst estimate " << with
            << " sigmas off approached from below, " << without << " by straight moves"
            << std::endl;
  EXPECT_LE(with, 3);
  EXPECT_GT(without, 3);
}

// The vision settle (issue 16), at real speed: on the shipped head (its ring
// decays to 5% within 150 ms) it waits about the fixed 300 ms; on a wobbly
// head (600 ms) it waits as long as it must, where the fixed guess captures
// a moving chart. session.json records each view's wait, and a plan
// made after the run counts the settle as it took there.
TEST_F(DaemonTest, TheVisionSettleWaitsAsLongAsTheHeadRings) {
  auto run = [&](const std::string& settle, double ring_ms, std::vector<double>* waits) {
    json config = SimConfig(dir_, PTHEAD_SOURCE_DIR);  // real speed
    config["sequence"] = {{"settle", settle}};
    config["sim"]["pan_tilt"] = {{"settle_ms", ring_ms}};
    TestDaemon daemon(dir_, config);
    RpcClient client(daemon.socket());
    Result(client, "subscribe", {{"topics", {"job"}}});
    const json end = RunJob(client);
    EXPECT_EQ(end["state"], "done") << end.dump(2);
    const fs::path session = end["result"]["session_path"].get<std::string>();
    const json doc = json::parse(std::ifstream(session / "session.json"));
    for (const json& v : doc["views"]) waits->push_back(v["settle_ms"]);
    // The views after a move are 1 and 2; the settled frame is the view's
    // first, which the plan counts from half a period on (frame_wait_s).
    const json plan = Result(client, "calibration.plan", {{"views", 3}});
    const double expected = settle == "time" ? 0.3
                                             : 1e-3 * ((*waits)[1] + (*waits)[2]) / 2 -
                                                   0.5 * plan["frame_period_s"].get<double>();
    EXPECT_NEAR(plan["settle_seconds"].get<double>(), expected, 1e-9) << plan.dump();
    EXPECT_EQ(daemon.Terminate(), 0);
    return end["result"]["rms_px"].get<double>();
  };
  std::vector<double> stiff, wobbly_time, wobbly_vision;
  const double stiff_rms = run("vision", 150, &stiff);
  const double time_rms = run("time", 600, &wobbly_time);
  const double vision_rms = run("vision", 600, &wobbly_vision);
  ASSERT_EQ(stiff.size(), 3u);
  ASSERT_EQ(wobbly_vision.size(), 3u);
  std::cout << "vision settle after each move: stiff head " << stiff[1] << ", " << stiff[2]
            << " ms (rms " << stiff_rms << " px); wobbly head " << wobbly_vision[1] << ", "
            << wobbly_vision[2] << " ms (rms " << vision_rms << " px) against the fixed "
            << wobbly_time[1] << " ms (rms " << time_rms << " px)" << std::endl;
  EXPECT_EQ(wobbly_time[1], 300);  // the default settle_ms
  // View 0: the head was still, the wait is from the run's start (the
  // bound leaves room for slow hosts, as above).
  EXPECT_LT(stiff[0], 5000);
  // The ring moves the image 0.49 px at the move's end, decaying with a
  // time constant of a third of the sim's settle_ms: the frame-to-frame
  // shift (about twice the amplitude at 12 Hz and 30 frames a second) stays
  // above settle_px, 0.01 px, for some 230 ms on the stiff head and 900 ms
  // on the wobbly one, and two more frames (67 ms) confirm it
  // (planned_bench has the means).
  // The two views after a move, averaged: the threshold meets a decaying
  // oscillation, so one view's wait varies by a ring's period or more. Only
  // the lower bounds are physics, with room for a chance agreement a period
  // early: a host that renders and delivers frames slowly (under
  // AddressSanitizer, a few a second) waits as many frames, longer on
  // either head (the stiff one 2290 and 1430 ms there, the wobbly 1870 and
  // 1510 ms). Beside the scene tests at -j2 the wobbly head once gave 660
  // ms, three periods early (why is not known); 600 still is twice what
  // the stiff head's physics allows.
  const double stiff_ms = (stiff[1] + stiff[2]) / 2;
  const double wobbly_ms = (wobbly_vision[1] + wobbly_vision[2]) / 2;
  EXPECT_GT(stiff_ms, 150);
  EXPECT_GT(wobbly_ms, 600);
  // On the wobbly head the fixed 300 ms captures a moving chart (0.11 px of
  // ring left), the vision settle a still one: the views fit worse (0.035
  // against 0.025 px RMS here, and under AddressSanitizer).
  EXPECT_GT(time_rms, vision_rms);
}

// Pointing and exports (issue 15): after `point` at a chart corner seen off-centre, by
// its pixel and by its world point, a fresh frame images that corner where
// predicted, within 3 sigmas, and within 1 px of the principal point. The
// sigma is the calibration's (predicted_error_px) with the detector's own
// noise (about rms_px) in each detection compared: the corner found after,
// and for a pixel target the corner found before.
TEST_F(DaemonTest, PointsAtAChartCornerByItsPixelOrItsWorldPoint) {
  TestDaemon daemon(dir_, Config());
  RpcClient client(daemon.socket());
  EXPECT_EQ(ErrorCode(client, "point", {{"pixel", {100, 100}}}), protocol::kNotFound);
  EXPECT_EQ(ErrorCode(client, "calibration.export", {{"format", "ros"}}), protocol::kNotFound);
  Result(client, "subscribe", {{"topics", {"job"}}});
  const json end = RunJob(client);
  ASSERT_EQ(end["state"], "done") << end.dump(2);
  const json exported = Result(client, "calibration.export", {{"format", "opencv"}});
  EXPECT_EQ(exported["format"], "opencv");
  EXPECT_EQ(exported.value("text", "").rfind("%YAML:1.0", 0), 0u) << exported.dump();
  EXPECT_EQ(ErrorCode(client, "calibration.export", {{"format", "ros"}, {"camera_name", "a b"}}),
            protocol::kInvalidParams);
  EXPECT_EQ(ErrorCode(client, "calibration.export", {{"format", "xml"}}), protocol::kInvalidParams);
  const json& c = end["result"];
  const Eigen::Vector2d principal(c["intrinsics"]["u0"], c["intrinsics"]["v0"]);
  auto corners = [&](const std::string& name) {
    const json shot = Result(client, "capture", {{"path", name}});
    auto image = pthead::image::ReadImage(shot.value("path", ""), calib::kMaxImagePixels);
    std::vector<Eigen::Vector2d> none(54, Eigen::Vector2d::Zero());
    if (!image.ok()) {
      ADD_FAILURE() << shot.dump();
      return none;
    }
    auto found = calib::DetectChessboard(calib::ToGrey8(*image), 9, 6);
    EXPECT_TRUE(found.ok()) << name;
    return found.ok() ? *found : none;
  };
  const calib::Chart chart{calib::Chart::Type::kChessboard, 9, 6, 0.025, {}};
  // The job ends as the head gets back to the start: let its ringing die
  // before the frame whose pixel is pointed at (`point` itself replies settled).
  std::this_thread::sleep_for(500ms);
  const std::vector<Eigen::Vector2d> before = corners("before.png");
  // Corner 0 by its pixel, from where the calibration left the head; then
  // the opposite corner by its world point, from there.
  for (const size_t k : {size_t{0}, size_t{53}}) {
    const bool by_pixel = k == 0;
    const Eigen::Vector3d world = chart.WorldPoints()[k];
    EXPECT_GT((before[k] - principal).norm(), 140.0) << "off-centre";
    const json r = by_pixel
                       ? Result(client, "point", {{"pixel", {before[k].x(), before[k].y()}}})
                       : Result(client, "point", {{"world", {world.x(), world.y(), world.z()}}});
    ASSERT_TRUE(r.contains("predicted_error_px")) << r.dump();
    const double sigma = r["predicted_error_px"];
    const Eigen::Vector2d predicted(r["predicted_pixel"][0], r["predicted_pixel"][1]);
    const Eigen::Vector2d seen = corners("after-" + std::to_string(k) + ".png")[k];
    std::cout << (by_pixel ? "pixel" : "world") << ": at " << r["position"]["pan_deg"] << ", "
              << r["position"]["tilt_deg"] << " deg, corner " << k << " seen "
              << (seen - principal).norm() << " px from the principal point, "
              << (seen - predicted).norm() << " px from where predicted (sigma " << sigma
              << " px)\n";
    EXPECT_GT(sigma, 0);
    EXPECT_LT((predicted - principal).norm(), 0.2) << "one step is 0.18 px";
    const double detections = by_pixel ? 2 : 1;
    EXPECT_LE((seen - predicted).norm(),
              3 * std::hypot(sigma, std::sqrt(detections) * c["rms_px"].get<double>()));
    EXPECT_LT((seen - principal).norm(), 1.0);
  }
  // Beyond the tilt limit (+30 degrees): 5 m above the camera. Bad targets.
  const json behind = client.Call("point", {{"world", {0.1, -5.0, 0.5}}});
  EXPECT_EQ(behind["error"]["code"], protocol::kLimitExceeded) << behind.dump();
  for (const json& bad :
       {json{{"pixel", {1, 2, 3}}}, json{{"world", {1, 2}}},
        json{{"pixel", {1, 2}}, {"world", {1, 2, 3}}}, json::object(),
        json{{"pixel", {1, 2}}, {"depth_m", -1}}, json{{"world", {0, 0, 1}}, {"depth_m", 1}},
        json{{"pixel", {"a", 2}}}, json{{"pxel", {1, 2}}}}) {
    EXPECT_EQ(ErrorCode(client, "point", bad), protocol::kInvalidParams) << bad.dump();
  }
}

TEST_F(DaemonTest, MovesInDegreesOrStepsAndRefusesLimits) {
  TestDaemon daemon(dir_, Config());
  RpcClient client(daemon.socket());
  json r = Result(client, "move", {{"pan_deg", 5}, {"tilt_deg", -2}});
  EXPECT_EQ(r["pan_steps"], 694);
  EXPECT_EQ(r["tilt_steps"], -278);
  r = Result(client, "move", {{"pan_steps", 100}, {"relative", true}});
  EXPECT_EQ(r["pan_steps"], 794);
  EXPECT_EQ(r["tilt_steps"], -278);
  json limit = client.Call("move", {{"pan_deg", 200}});
  ASSERT_TRUE(limit.contains("error"));
  EXPECT_EQ(limit["error"]["code"], protocol::kLimitExceeded);
  EXPECT_NE(limit["error"]["message"].get<std::string>().find("outside the limits"),
            std::string::npos);
  EXPECT_EQ(limit["error"]["data"]["error"], "limit");
  r = Result(client, "home");
  EXPECT_EQ(r["pan_steps"], 0);
  r = Result(client, "move", {{"tilt_deg", 1}, {"wait", false}});
  EXPECT_EQ(r["moving"], true);
  std::this_thread::sleep_for(500ms);
  EXPECT_EQ(Result(client, "status")["tilt_steps"], 139);
}

TEST_F(DaemonTest, BusyWhileAJobRunsAndStopAlwaysWorks) {
  json config = Config();
  // Real time: the move to view 1 (5 degrees) outlasts the requests below
  // on a loaded machine, so that the stop finds it under way.
  config["sim"]["time_scale"] = 1;
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  RpcClient other(daemon.socket());
  Result(client, "subscribe", {{"topics", {"job"}}});
  const json started = Result(client, "calibrate");
  const int id = started["job"];
  ASSERT_TRUE(client.WaitEvent("job", [&](const json& e) {
    return e["step"]["what"].get<std::string>().rfind("moving to view 1", 0) == 0;
  }));
  EXPECT_EQ(ErrorCode(other, "move", {{"pan_deg", 1}}), protocol::kBusy);
  EXPECT_EQ(ErrorCode(other, "calibrate"), protocol::kBusy);
  EXPECT_EQ(ErrorCode(other, "capture"), protocol::kBusy);
  EXPECT_EQ(Result(other, "status")["state"], "calibrating");
  const json stopped = Result(other, "stop");
  EXPECT_EQ(stopped["stopped"], true);
  auto end = client.WaitEvent(
      "job", [&](const json& e) { return e["state"] == "cancelled"; }, 10s);
  ASSERT_TRUE(end.has_value());
  EXPECT_EQ((*end)["error"]["code"], protocol::kCancelled);
  // Stopped means stopped: the head stays where it halted, short of view 1.
  std::this_thread::sleep_for(300ms);
  const json status = Result(other, "status");
  EXPECT_EQ(status["moving"], false);
  EXPECT_EQ(status["state"], "idle");
  EXPECT_LT(status["tilt_steps"].get<int>(), 694);
  EXPECT_EQ(Result(other, "job.get", {{"job", id}})["state"], "cancelled");
  EXPECT_EQ(ErrorCode(other, "calibration.get"), protocol::kNotFound);
}

TEST_F(DaemonTest, CancelStopsThenReturnsAndKeepsTheCalibration) {
  TestDaemon daemon(dir_, Config());
  RpcClient client(daemon.socket());
  Result(client, "subscribe", {{"topics", {"job"}}});
  ASSERT_EQ(RunJob(client)["state"], "done");
  const std::string created = Result(client, "calibration.get")["created"];
  Result(client, "move", {{"pan_deg", -3}, {"tilt_deg", 1}});
  const json started = Result(client, "calibrate");
  ASSERT_TRUE(client.WaitEvent("job", [&](const json& e) {
    return e["job"] == started["job"] &&
           e["step"]["what"].get<std::string>().rfind("moving to view 2", 0) == 0;
  }));
  const json cancel = Result(client, "job.cancel", {{"job", started["job"]}});
  EXPECT_EQ(cancel["cancelling"], true);
  auto end = client.WaitEvent("job", [&](const json& e) { return e["state"] == "cancelled"; });
  ASSERT_TRUE(end.has_value());
  EXPECT_NE((*end)["error"]["message"].get<std::string>().find("cancelled"), std::string::npos);
  const json status = Result(client, "status");
  EXPECT_EQ(status["pan_steps"], -417);  // back where it started
  EXPECT_EQ(status["tilt_steps"], 139);
  EXPECT_EQ(Result(client, "calibration.get")["created"], created);  // unchanged
}

TEST_F(DaemonTest, ARestartKeepsTheCalibration) {
  json config = Config();
  json before;
  {
    TestDaemon daemon(dir_, config);
    RpcClient client(daemon.socket());
    Result(client, "subscribe", {{"topics", {"job"}}});
    ASSERT_EQ(RunJob(client)["state"], "done");
    before = Result(client, "calibration.get");
    EXPECT_EQ(daemon.Terminate(), 0);
  }
  std::ifstream last(dir_ / "state" / "last_job");
  int first_job = 0;
  last >> first_job;
  // Numbers are reserved on disk 16 at a time, before anyone hears one.
  EXPECT_EQ(first_job, 16);
  std::ifstream in(dir_ / "state" / "calibration.json");
  const json file = json::parse(in);
  TestDaemon again(dir_, config);
  RpcClient client(again.socket());
  const json after = Result(client, "calibration.get");
  // Whole documents, member by member: the file, and what was served before.
  for (const auto& [key, value] : file.items()) {
    EXPECT_EQ(after.value(key, json()), value) << key;
    EXPECT_EQ(before.value(key, json()), value) << key;
  }
  EXPECT_EQ(after.size(), file.size()) << after.dump();
  EXPECT_EQ(before.size(), file.size()) << before.dump();
  EXPECT_EQ(Result(client, "status")["calibration"]["present"], true);
  // Job numbers go on past the reserved ones: job 1 is not a new job's.
  EXPECT_EQ(ErrorCode(client, "job.get", {{"job", 1}}), protocol::kNotFound);
  Result(client, "subscribe", {{"topics", {"job"}}});
  EXPECT_EQ(RunJob(client)["job"], 17);
}

// The lens the camera reports is recorded with a calibration (camera.lens);
// after a refocus (here while the daemon was down) verify and point say so,
// naming the control.
TEST_F(DaemonTest, ALensRefocusedSinceTheCalibrationIsNamedByVerifyAndPoint) {
  json config = Config();
  config["sim"]["camera"]["lens"] = {{"focus", 30}, {"zoom", 100}};
  {
    TestDaemon daemon(dir_, config);
    RpcClient client(daemon.socket());
    Result(client, "subscribe", {{"topics", {"job"}}});
    const json end = RunJob(client);
    ASSERT_EQ(end["state"], "done") << end.dump(2);
    EXPECT_EQ(end["result"]["camera"]["lens"], json({{"focus", 30}, {"zoom", 100}}));
    const json same = RunJob(client, {{"views", 3}}, "verify");
    ASSERT_EQ(same["state"], "done") << same.dump(2);
    EXPECT_EQ(same["result"]["warnings"], json::array());
    EXPECT_EQ(daemon.Terminate(), 0);
  }
  config["sim"]["camera"]["lens"]["focus"] = 45;
  TestDaemon again(dir_, config);
  RpcClient client(again.socket());
  Result(client, "subscribe", {{"topics", {"job"}}});
  const std::string words =
      "the lens's focus (sim.camera.lens.focus) is 45, and the calibration was made at 30";
  const json verified = RunJob(client, {{"views", 3}}, "verify");
  ASSERT_EQ(verified["state"], "done") << verified.dump(2);
  ASSERT_EQ(verified["result"]["warnings"].size(), 1u) << verified.dump(2);
  EXPECT_NE(verified["result"]["warnings"][0].get<std::string>().find(words), std::string::npos)
      << verified["result"]["warnings"];
  const json c = Result(client, "calibration.get");
  const json pointed =
      Result(client, "point", {{"pixel", {c["intrinsics"]["u0"], c["intrinsics"]["v0"]}}});
  ASSERT_EQ(pointed["warnings"].size(), 1u) << pointed.dump(2);
  EXPECT_NE(pointed["warnings"][0].get<std::string>().find(words), std::string::npos);
}

// Every calibration stays in its session folder; calibration.list names
// them with their last verify, calibration.use makes an earlier one current
// again (not while a calibration runs), and a restart keeps it all.
TEST_F(DaemonTest, EveryCalibrationIsKeptAndAnEarlierOneCanBeUsedAgain) {
  const json config = Config();
  json first, second;
  {
    TestDaemon daemon(dir_, config);
    RpcClient client(daemon.socket());
    EXPECT_EQ(Result(client, "calibration.list")["calibrations"], json::array());
    Result(client, "subscribe", {{"topics", {"job"}}});
    first = RunJob(client)["result"];
    ASSERT_TRUE(first.contains("created")) << first.dump();
    ASSERT_EQ(RunJob(client, {{"views", 3}}, "verify")["state"], "done");
    const json started = Result(client, "calibrate", {{"method", "closed-form"}});
    // A running calibration becomes current at its end: no use meanwhile.
    EXPECT_EQ(ErrorCode(client, "calibration.use", {{"session", first["session"]}}),
              protocol::kBusy);
    auto end = client.WaitEvent(
        "job", [&](const json& e) { return e["job"] == started["job"] && e["state"] == "done"; });
    ASSERT_TRUE(end.has_value());
    second = (*end)["result"];
    EXPECT_EQ(daemon.Terminate(), 0);
  }
  // The sessions keep them, whole.
  for (const json& c : {first, second}) {
    std::ifstream in(dir_ / "state" / c["session"].get<std::string>() / "calibration.json");
    ASSERT_TRUE(in.good()) << c["session"];
    EXPECT_EQ(json::parse(in)["created"], c["created"]);
  }
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  json list = Result(client, "calibration.list")["calibrations"];
  ASSERT_EQ(list.size(), 2u) << list.dump(2);
  EXPECT_EQ(list[0]["session"], first["session"]);
  EXPECT_EQ(list[0]["method"], "lm");
  EXPECT_EQ(list[0]["verdict"], "usable");  // the paper's sequence (docs/calibration.md)
  EXPECT_EQ(first["quality"]["verdict"], "usable");
  EXPECT_EQ(list[0]["current"], false);
  ASSERT_TRUE(list[0]["verify"].is_object()) << list.dump(2);
  EXPECT_EQ(list[0]["verify"]["verdict"], "ok");
  EXPECT_GT(list[0]["verify"]["factor"].get<double>(), 0);
  EXPECT_EQ(list[1]["method"], "closed-form");
  EXPECT_EQ(list[1]["current"], true);
  EXPECT_TRUE(list[1]["verify"].is_null());
  // Back to the first: atomically, with its report, and kept over a restart.
  const json used = Result(client, "calibration.use", {{"session", first["session"]}});
  EXPECT_EQ(used["created"], first["created"]);
  EXPECT_TRUE(used["report_path"].is_string()) << used.dump();
  EXPECT_EQ(Result(client, "calibration.get")["created"], first["created"]);
  EXPECT_NE(Result(client, "calibration.report")["path"].get<std::string>().find(
                first["session"].get<std::string>()),
            std::string::npos);
  list = Result(client, "calibration.list")["calibrations"];
  EXPECT_EQ(list[0]["current"], true);
  EXPECT_EQ(list[1]["current"], false);
  for (const char* bad : {"../etc", "sessions/../../x", "/tmp/x", "sessions"}) {
    EXPECT_EQ(ErrorCode(client, "calibration.use", {{"session", bad}}), protocol::kInvalidParams)
        << bad;
  }
  EXPECT_EQ(ErrorCode(client, "calibration.use", {{"session", "sessions/1999-01-01T00-00-00Z"}}),
            protocol::kNotFound);
  EXPECT_EQ(ErrorCode(client, "calibration.use", {{"session", list[0]["verify"]["session"]}}),
            protocol::kNotFound);  // a verify's session keeps no calibration
  EXPECT_EQ(daemon.Terminate(), 0);
  TestDaemon again(dir_, config);
  RpcClient after(again.socket());
  EXPECT_EQ(Result(after, "calibration.get")["created"], first["created"]);
}

// calibration.compare: two calibrations of one head agree within their
// sigmas; after the camera is turned a degree on its mount, the next one
// does not, and says so in its pointing. B is the current one by default.
TEST_F(DaemonTest, CalibrationsOfOneHeadCompareConsistentAndAMovedCameraDoesNot) {
  json config = Config();
  json first, second, moved;
  {
    TestDaemon daemon(dir_, config);
    RpcClient client(daemon.socket());
    Result(client, "subscribe", {{"topics", {"job"}}});
    EXPECT_EQ(ErrorCode(client, "calibration.compare", {{"a", "current"}}), protocol::kNotFound);
    first = RunJob(client)["result"];
    Result(client, "move", {{"pan_deg", 1.0}, {"tilt_deg", -0.5}});
    second = RunJob(client)["result"];
    ASSERT_TRUE(first.contains("session") && second.contains("session"));
    // Right pairs pass the default max_factor 2 in 39 of 40 rendered runs
    // (docs/calibration.md); which frames a run grabs depends on the load,
    // so the test allows 3, where a knocked camera below gives above 5.
    const json c =
        Result(client, "calibration.compare", {{"a", first["session"]}, {"max_factor", 3}});
    EXPECT_EQ(c["b"]["session"], second["session"]);
    EXPECT_EQ(c["verdict"], "consistent") << c["reasons"].dump(2);
    EXPECT_LT(c["factor"].get<double>(), 3.0);
    EXPECT_GT(c["factor"].get<double>(), 0.0);
    EXPECT_EQ(c["projection"]["difference"].size(), 16u * 12u);
    EXPECT_EQ(c["range_m"], 5.0);
    const json near = Result(client, "calibration.compare",
                             {{"a", first["session"]}, {"b", second["session"]}, {"range_m", 2}});
    EXPECT_EQ(near["range_m"], 2.0);
    EXPECT_EQ(ErrorCode(client, "calibration.compare", json::object()), protocol::kInvalidParams);
    EXPECT_EQ(ErrorCode(client, "calibration.compare", {{"a", first["session"]}, {"range_m", 0}}),
              protocol::kInvalidParams);
    EXPECT_EQ(ErrorCode(client, "calibration.compare", {{"a", first["session"]}, {"c", 1}}),
              protocol::kInvalidParams);
    EXPECT_EQ(ErrorCode(client, "calibration.compare", {{"a", "sessions/1999-01-01T00-00-00Z"}}),
              protocol::kNotFound);
    EXPECT_EQ(daemon.Terminate(), 0);
  }
  // Knocked: the camera turned a degree about its vertical axis.
  const double a = 1.0 * 3.14159265358979 / 180;
  config["sim"]["camera_from_robot"]["R"] = {
      {std::cos(a), 0, std::sin(a)}, {0, 1, 0}, {-std::sin(a), 0, std::cos(a)}};
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  Result(client, "subscribe", {{"topics", {"job"}}});
  moved = RunJob(client)["result"];
  const json c = Result(client, "calibration.compare", {{"a", first["session"]}});
  EXPECT_EQ(c["verdict"], "inconsistent") << c.dump(2);
  EXPECT_GT(c["pointing"]["factor"].get<double>(), 5.0) << c["reasons"].dump(2);
  EXPECT_NEAR(std::hypot(c["fitted_rotation_deg"][0].get<double>(),
                         c["fitted_rotation_deg"][1].get<double>(),
                         c["fitted_rotation_deg"][2].get<double>()),
              1.0, 0.2);
  EXPECT_EQ(daemon.Terminate(), 0);
}

TEST_F(DaemonTest, CalibrateRefusesMotionsThatCannotCalibrateBeforeMoving) {
  TestDaemon daemon(dir_, Config());
  RpcClient client(daemon.socket());
  const std::pair<json, std::string> cases[] = {
      {json::array({{{"roll_deg", 5}}, {{"tilt_deg", 5}}}),
       "motions[0].roll_deg: unknown member (known: pan_deg, tilt_deg)"},
      {json::array({json::object(), {{"tilt_deg", 5}}}), "motions[0]: expected a motion"},
      {json::array({{{"pan_deg", 5}}}), "motions: expected an array of 2 to 64 motions"},
      {json::array({{{"tlt_deg", 5}}, {{"pan_deg", 5}}}), "did you mean tilt_deg?"}};
  for (const auto& [motions, words] : cases) {
    const json r = client.Call("calibrate", {{"motions", motions}});
    ASSERT_TRUE(r.contains("error")) << r.dump();
    EXPECT_EQ(r["error"]["code"], protocol::kInvalidParams) << r.dump();
    EXPECT_NE(r["error"]["message"].get<std::string>().find(words), std::string::npos) << r.dump();
  }
  const json status = Result(client, "status");
  EXPECT_TRUE(status["job"].is_null()) << status.dump();
  EXPECT_EQ(status["pan_steps"], 0);
  EXPECT_EQ(status["tilt_steps"], 0);
}

TEST_F(DaemonTest, StepsOutOfRangeSaySo) {
  TestDaemon daemon(dir_, Config());
  RpcClient client(daemon.socket());
  const json r = client.Call("move", {{"pan_steps", 2147483648LL}});
  EXPECT_EQ(r["error"]["code"], protocol::kInvalidParams) << r.dump();
  EXPECT_EQ(r["error"]["message"],
            "pan_steps 2147483648 is out of range (-1000000000 to 1000000000 steps)");
  const json half = client.Call("move", {{"tilt_steps", 1.5}});
  EXPECT_EQ(half["error"]["message"], "tilt_steps must be an integer number of steps, got 1.5");
}

TEST_F(DaemonTest, ASecondDaemonOnTheStateFolderIsRefused) {
  TestDaemon daemon(dir_, Config());
  json other = Config();
  other["socket"] = (dir_ / "other.sock").string();
  fs::create_directories(dir_ / "other");
  test::Daemon second(dir_ / "other", other, std::string(PTHEAD_BIN_DIR) + "/ptheadd");
  EXPECT_NE(second.error().find("ptheadd exited at start-up"), std::string::npos) << second.error();
  EXPECT_NE(second.error().find("is in use by another ptheadd (pid " +
                                std::to_string(daemon.pid()) + ")"),
            std::string::npos)
      << second.error();
  RpcClient client(daemon.socket());
  EXPECT_EQ(Result(client, "status")["state"], "idle");
}

TEST_F(DaemonTest, ACorruptCalibrationIsSetAsideAndNamed) {
  const std::string bad[] = {R"({"format": "pthead-calibration/1", "image_size": [12)", "[1,2]",
                             R"({"format": "pthead-calibration/1", "image_size": "big"})"};
  for (const std::string& text : bad) {
    fs::remove_all(dir_ / "state");
    fs::create_directories(dir_ / "state");
    std::ofstream(dir_ / "state" / "calibration.json") << text;
    TestDaemon daemon(dir_, Config());
    RpcClient client(daemon.socket());
    const json c = Result(client, "status")["calibration"];
    EXPECT_EQ(c["present"], false) << text;
    ASSERT_TRUE(c["set_aside"].is_string()) << c.dump();
    const std::string said = c["set_aside"];
    EXPECT_NE(said.find("moved to " + (dir_ / "state").string() + "/calibration.json.corrupt-"),
              std::string::npos)
        << said;
    EXPECT_FALSE(fs::exists(dir_ / "state" / "calibration.json"));
    int kept = 0;
    for (const auto& e : fs::directory_iterator(dir_ / "state")) {
      if (e.path().filename().string().rfind("calibration.json.corrupt-", 0) != 0) continue;
      std::ifstream in(e.path());
      EXPECT_EQ(std::string(std::istreambuf_iterator<char>(in), {}), text);
      ++kept;
    }
    EXPECT_EQ(kept, 1) << text;
  }
}

TEST_F(DaemonTest, EveryErrorCode) {
  json config = Config();
  config["sim"]["camera"]["faults"] = {{"stop_after_frames", 6}};  // two runs of three views
  config["sequence"]["frame_timeout_ms"] = 500;
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  auto raw = [&](const std::string& line) {
    client.SendRaw(line + "\n");
    auto reply = client.ReadLine(5s);
    return reply ? json::parse(*reply, nullptr, false) : json();
  };
  EXPECT_EQ(raw("{\"jsonrpc\": \"2.0\", \"method\": ")["error"]["code"], protocol::kParseError);
  EXPECT_EQ(raw("{\"jsonrpc\": \"1.0\", \"id\": 1, \"method\": \"status\"}")["error"]["code"],
            protocol::kInvalidRequest);
  EXPECT_EQ(ErrorCode(client, "no.such.method"), protocol::kMethodNotFound);
  EXPECT_EQ(ErrorCode(client, "move", {{"pan_deg", "five"}}), protocol::kInvalidParams);
  EXPECT_EQ(ErrorCode(client, "move", {{"pan_deg", 1}, {"speed", 3}}), protocol::kInvalidParams);
  const json misspelt = client.Call("move", {{"til_deg", 1}});
  EXPECT_EQ(misspelt["error"]["message"].get<std::string>().rfind(
                "unknown parameter \"til_deg\"; did you mean \"tilt_deg\"?; this method takes "
                "pan_deg, tilt_deg",
                0),
            0u)
      << misspelt.dump();
  EXPECT_EQ(ErrorCode(client, "move", {{"pan_deg", 400}}), protocol::kLimitExceeded);
  EXPECT_EQ(ErrorCode(client, "job.get", {{"job", 99}}), protocol::kNotFound);
  EXPECT_EQ(ErrorCode(client, "capture", {{"path", "../../etc/x.png"}}), protocol::kInvalidParams);
  // The chart out of view in the second view.
  Result(client, "subscribe", {{"topics", {"job"}}});
  json failed = RunJob(client, {{"motions", {{{"pan_deg", 60}}, {{"tilt_deg", 5}}}}});
  EXPECT_EQ(failed["state"], "failed");
  EXPECT_EQ(failed["error"]["code"], protocol::kChartNotFound) << failed.dump();
  EXPECT_NE(failed["error"]["message"].get<std::string>().find("view 1 (2 of 3)"),
            std::string::npos);
  EXPECT_EQ(Result(client, "status")["pan_steps"], 0);  // returned
  // Both motions about one axis: the data cannot determine the calibration.
  json degenerate = RunJob(
      client, {{"motions", {{{"pan_deg", 2}}, {{"pan_deg", 4}}}}, {"method", "closed-form"}});
  EXPECT_EQ(degenerate["state"], "failed");
  EXPECT_EQ(degenerate["error"]["code"], protocol::kCalibrationFailed) << degenerate.dump();
  // The camera has delivered its frames: it times out now.
  EXPECT_EQ(ErrorCode(client, "capture"), protocol::kHardwareTimeout);
  // Busy: a move while another runs.
  RpcClient other(daemon.socket());
  Result(client, "move", {{"pan_deg", 20}, {"wait", false}});
  EXPECT_EQ(ErrorCode(other, "home"), protocol::kBusy);
}

TEST_F(DaemonTest, TheSerialDriverOnTheSimulatedFirmware) {
  const std::string link = (dir_ / "ptu").string();
  json config = SerialConfig(link, 2000);
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  const json status = Result(client, "status");
  EXPECT_NE(status["pan_tilt"].get<std::string>().find("serial PTU on " + link), std::string::npos);
  Result(client, "subscribe", {{"topics", {"job"}}});
  const json end = RunJob(client);
  ASSERT_EQ(end["state"], "done") << end.dump(2) << daemon.Log();
  ExpectGroundTruth(end["result"]);
  EXPECT_EQ(Result(client, "status")["pan_steps"], 0);
}

// A unit as real ones come: its own tilt resolution, left in slaved mode by
// a previous host, and printing its power-up banner as the daemon opens it.
TEST_F(DaemonTest, ARealisticSerialUnitMovesWhereAskedAndCalibrates) {
  const std::string link = (dir_ / "ptu").string();
  json config = SerialConfig(link, 1000);
  config["sim"]["pan_tilt"] = {{"tilt_step_deg", 46.2857 / 3600}};
  config["sim"]["firmware"] = {{"start_slaved", true}, {"power_up_ms", 300}};
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  const json moved = Result(client, "move", {{"pan_deg", 5}, {"tilt_deg", 5}});
  EXPECT_NEAR(moved["pan_deg"].get<double>(), 5, 0.0072 / 2) << moved.dump();
  EXPECT_NEAR(moved["tilt_deg"].get<double>(), 5, 46.2857 / 3600 / 2) << moved.dump();
  EXPECT_EQ(moved["tilt_steps"], 389);  // 5 degrees at 46.2857 arc-seconds a step
  const json status = Result(client, "status");
  EXPECT_NEAR(status["tilt_deg"].get<double>(), 5, 46.2857 / 3600 / 2) << status.dump();
  Result(client, "home");
  Result(client, "subscribe", {{"topics", {"job"}}});
  const json end = RunJob(client);
  ASSERT_EQ(end["state"], "done") << end.dump(2) << daemon.Log();
  ExpectGroundTruth(end["result"]);
  for (const auto& folder : fs::directory_iterator(dir_ / "state" / "sessions")) {
    std::ifstream in(folder.path() / "session.json");
    const json session = json::parse(in, nullptr, false);
    EXPECT_NEAR(session["tilt_step_deg"].get<double>(), 46.2857 / 3600, 1e-9) << session.dump();
    EXPECT_DOUBLE_EQ(session["pan_step_deg"].get<double>(), 0.0072);
    EXPECT_EQ(session["views"][1]["tilt_steps"], 389);
  }
}

// An Ethernet unit (PTU-E46, D48E): the firmware on a loopback TCP port and
// pan_tilt.device "tcp:127.0.0.1:PORT"; the demo's calibration as over a pty.
TEST_F(DaemonTest, AnEthernetUnitOverTcpCalibrates) {
  // A free port: bound, read back and closed; the daemon's firmware takes it.
  const int probe = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof addr;
  ASSERT_EQ(::bind(probe, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
  ASSERT_EQ(::getsockname(probe, reinterpret_cast<sockaddr*>(&addr), &len), 0);
  ::close(probe);
  const std::string device = "tcp:127.0.0.1:" + std::to_string(ntohs(addr.sin_port));
  json config = SerialConfig(device, 1000);
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  const json status = Result(client, "status");
  EXPECT_NE(status["pan_tilt"].get<std::string>().find("serial PTU on " + device),
            std::string::npos)
      << status.dump();
  Result(client, "subscribe", {{"topics", {"job"}}});
  const json done = RunJob(client);
  ASSERT_EQ(done["state"], "done") << done.dump(2) << daemon.Log();
  ExpectGroundTruth(done["result"]);
}

// The shipped config/sim-serial.json: the simulated head's truth, its unit
// driven through the serial driver on the firmware the daemon serves itself.
// It is config/sim-head.json but for the unit, so the two truths never part.
TEST_F(DaemonTest, TheShippedSerialSimConfigCalibratesThroughTheSerialDriver) {
  std::ifstream serial_in(PTHEAD_SOURCE_DIR "/config/sim-serial.json");
  std::ifstream head_in(PTHEAD_SOURCE_DIR "/config/sim-head.json");
  json config = json::parse(serial_in);
  json head = json::parse(head_in);
  EXPECT_EQ(config["sim"]["serve_ptu"], config["pan_tilt"]["device"]);
  json same = config;
  same["pan_tilt"] = head["pan_tilt"];
  same["sim"].erase("serve_ptu");
  EXPECT_EQ(same, head);
  const std::string link = (dir_ / "ptu").string();
  config["sim"]["serve_ptu"] = link;
  config["pan_tilt"]["device"] = link;
  const json fast = Config();
  for (const char* key : {"socket", "state_dir", "sequence"}) config[key] = fast[key];
  config["sim"]["time_scale"] = fast["sim"]["time_scale"];
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  EXPECT_NE(Result(client, "status")["pan_tilt"].get<std::string>().find("serial PTU on " + link),
            std::string::npos);
  Result(client, "subscribe", {{"topics", {"job"}}});
  const json done = RunJob(client);
  ASSERT_EQ(done["state"], "done") << done.dump(2) << daemon.Log();
  ExpectGroundTruth(done["result"]);
}

// The shipped config/sim-scene-{near,far}.json are config/sim-head.json (the
// truth) with the scene in view, the drawings' start for the solve, and the
// encoder's prior a hundredth of a step: the simulated unit's angles are
// its steps.
TEST_F(DaemonTest, TheShippedSceneConfigsAreTheSimulatedHeadInASceneWithItsDrawings) {
  std::ifstream head_in(PTHEAD_SOURCE_DIR "/config/sim-head.json");
  const json head = json::parse(head_in);
  for (const char* kind : {"near", "far"}) {
    std::ifstream in(std::string(PTHEAD_SOURCE_DIR "/config/sim-scene-") + kind + ".json");
    json config = json::parse(in);
    EXPECT_EQ(config["sim"]["scene"]["surroundings"], kind);
    EXPECT_TRUE(config["calibration"]["scene"].contains("focal_px")) << kind;
    EXPECT_TRUE(config["calibration"]["scene"].contains("offset_m")) << kind;
    EXPECT_EQ(config["pan_tilt"]["encoder_sigma_steps"], 0.01) << kind;
    config["pan_tilt"].erase("encoder_sigma_steps");
    config["sim"].erase("scene");
    config.erase("calibration");
    EXPECT_EQ(config, head) << kind;
  }
}

// calibrate {"target": "scene"}: no chart in view, the head calibrates on
// its surroundings from the config's drawings; the result is a calibration
// with no world frame that point aims with at a pixel, not a world point,
// and that verify and planning do not take for a chart's.
TEST_F(DaemonTest, CalibratesOnTheSceneItSeesWithoutAChart) {
  json config = SceneConfig();
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  Result(client, "subscribe", {{"topics", {"job"}}});
  // Refused before the head moves.
  const std::pair<json, std::string> bad[] = {
      {{{"target", "wall"}}, "target must be \"chart\" (the default) or \"scene\""},
      {{{"target", "scene"}, {"grid", {1, 5}}}, "grid must be [pan, tilt]"},
      {{{"target", "scene"}, {"span_deg", {20}}}, "span_deg must be [pan, tilt]"},
      {{{"target", "scene"}, {"model", "opencv5"}}, "model must be \"pinhole\""},
      {{{"target", "scene"}, {"motions", "planned"}}, "unknown parameter \"motions\""}};
  for (const auto& [params, words] : bad) {
    const json r = client.Call("calibrate", params);
    ASSERT_TRUE(r.contains("error")) << r.dump();
    EXPECT_EQ(r["error"]["code"], protocol::kInvalidParams) << r.dump();
    EXPECT_NE(r["error"]["message"].get<std::string>().find(words), std::string::npos) << r.dump();
  }
  // A span beyond the unit's limits fails in the job, naming the fix.
  const json wide = RunSceneJob(client, {{"target", "scene"}, {"span_deg", {20, 80}}});
  EXPECT_EQ(wide["state"], "failed") << wide.dump();
  EXPECT_NE(wide.dump().find("narrow span_deg"), std::string::npos) << wide.dump();

  const json done =
      RunSceneJob(client, {{"target", "scene"}, {"grid", {4, 4}}, {"span_deg", {12, 12}}});
  ASSERT_EQ(done["state"], "done") << done.dump(2) << daemon.Log();
  const json& c = done["result"];
  EXPECT_EQ(c["target"], "scene");
  EXPECT_TRUE(c["camera_from_world"].is_null());
  EXPECT_NEAR(c["intrinsics"]["ku"].get<double>(), 700, 1.0);
  EXPECT_NEAR(c["intrinsics"]["kv"].get<double>(), 700, 1.0);
  EXPECT_NEAR(c["intrinsics"]["u0"].get<double>(), 320, 1.0);
  EXPECT_NEAR(c["intrinsics"]["v0"].get<double>(), 240, 1.0);
  EXPECT_GT(c["stddev"]["ku"].get<double>(), 0);
  EXPECT_GT(c["solver"]["solve_time_s"].get<double>(), 0);
  // The run's physical minimum from the unit's speeds (daemon_bench times it).
  EXPECT_GT(c["minimum_seconds"].get<double>(), 0) << c.dump();
  const json& scene = c["scene"];
  EXPECT_EQ(scene["views"], 16);
  EXPECT_GT(scene["tracks"].get<int>(), 500);
  // The tracks the solve dropped as misfits count as outliers (about 10%).
  EXPECT_GT(scene["inlier_share"].get<double>(), 0.85) << scene.dump();
  EXPECT_GT(scene["misfit_tracks"].get<int>(), 0) << scene.dump();
  EXPECT_NEAR(scene["offset_m"].get<double>(), std::hypot(0.05, 0.03), 1e-9);
  EXPECT_EQ(scene["offset_from"], "the config (calibration.scene.offset_m)");
  EXPECT_EQ(scene["grid"], json({4, 4}));
  EXPECT_LT(scene["moved_share"].get<double>(), 0.05);
  EXPECT_FALSE(c["quality"].contains("projection_px_at_chart")) << c["quality"].dump();
  // Its report: the numbers, the scene's, and each view with its features.
  ASSERT_TRUE(c["report_path"].is_string()) << c.dump();
  const std::string page = ReadText(c["report_path"].get<std::string>());
  for (const char* text :
       {"Calibration on the scene of", "features a view (the fewest)", "view 15: ", " features"}) {
    EXPECT_NE(page.find(text), std::string::npos) << text;
  }
  EXPECT_EQ(page.find("camera_from_world"), std::string::npos);
  EXPECT_EQ(Result(client, "status")["pan_steps"], 0);  // back where it began

  // point: a pixel at a depth or at infinity; not a world point.
  const json aimed = Result(client, "point", {{"pixel", {500, 100}}});
  // At infinity: the pixel's ray as far as a depth may be (1000 km).
  EXPECT_GT(Eigen::Vector3d(aimed["target_base_m"][0], aimed["target_base_m"][1],
                            aimed["target_base_m"][2])
                .norm(),
            9e5)
      << aimed.dump();
  EXPECT_LT(aimed["predicted_error_px"].get<double>(), 1.0) << aimed.dump();
  EXPECT_TRUE(Result(client, "point", {{"pixel", {320, 240}}, {"depth_m", 2}}).is_object());
  const json world = client.Call("point", {{"world", {0, 0, 1}}});
  ASSERT_TRUE(world.contains("error")) << world.dump();
  EXPECT_NE(world["error"]["message"].get<std::string>().find("the current one is a scene's"),
            std::string::npos)
      << world.dump();
  EXPECT_EQ(ErrorCode(client, "verify"), protocol::kNotFound);
  // Read back whole after a restart.
  EXPECT_EQ(daemon.Terminate(), 0);
  TestDaemon again(dir_, config);
  RpcClient after(again.socket());
  const json got = Result(after, "calibration.get");
  EXPECT_EQ(got["target"], "scene");
  EXPECT_EQ(got["scene"], scene);
  EXPECT_EQ(got["intrinsics"], c["intrinsics"]);
}

// A head built to a tolerance (the tilt axis skewed 0.1 degree, 3 mm off
// the pan axis), calibrated on the scene with the axes kinematics: the skew
// within 3 sigmas, the intrinsics within a pixel.
TEST_F(DaemonTest, CalibratesASkewedHeadOnTheSceneWithTheAxesKinematics) {
  json config = SceneConfig();
  config["sim"]["pan_tilt"] = {{"axis_skew_deg", 0.1}, {"tilt_axis_offset_m", {0, 0, 0.003}}};
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  Result(client, "subscribe", {{"topics", {"job"}}});
  const json bad = client.Call("calibrate", {{"target", "scene"}, {"kinematics", "bent"}});
  EXPECT_EQ(bad["error"]["code"], protocol::kInvalidParams) << bad.dump();
  const json end = RunSceneJob(
      client,
      {{"target", "scene"}, {"grid", {4, 4}}, {"span_deg", {12, 12}}, {"kinematics", "axes"}});
  ASSERT_EQ(end["state"], "done") << end.dump(2) << daemon.Log();
  const json& c = end["result"];
  ASSERT_EQ(c["kinematics"]["model"], "axes") << c.dump();
  ExpectWithin3Sigma("axis_skew_deg", c["kinematics"]["axis_skew_deg"], 0.1,
                     c["stddev"]["kinematics"]["axis_skew_deg"]);
  for (const char* k : {"ku", "kv"}) EXPECT_NEAR(c["intrinsics"][k].get<double>(), 700, 1.0) << k;
  EXPECT_NEAR(c["intrinsics"]["u0"].get<double>(), 320, 1.0);
  EXPECT_NEAR(c["intrinsics"]["v0"].get<double>(), 240, 1.0);
  std::cout << "axes on the scene: skew " << c["kinematics"]["axis_skew_deg"] << " +- "
            << c["stddev"]["kinematics"]["axis_skew_deg"] << " deg, offset "
            << c["kinematics"]["axis_offset_m"] << " +- "
            << c["stddev"]["kinematics"]["axis_offset_m"] << " m; " << c["intrinsics"].dump()
            << std::endl;
}

// The check without a chart: a scene calibration records its checks'
// first reference from its own views, so the first verify {"target":
// "scene"} after it already says ok; after a restart with the camera turned
// 0.05 degree on its mount, or refocused (ku and kv 0.5% more), it says
// changed and by how much.
TEST_F(DaemonTest, TheSceneCheckTellsACameraTurnedOnItsMountOrRefocused) {
  json config = SceneConfig();
  json check_params = {{"target", "scene"}};
  {
    TestDaemon daemon(dir_, config);
    RpcClient client(daemon.socket());
    Result(client, "subscribe", {{"topics", {"job"}}});
    EXPECT_EQ(ErrorCode(client, "verify", check_params), protocol::kNotFound);  // no calibration
    const json calibrated =
        RunSceneJob(client, {{"target", "scene"}, {"grid", {4, 4}}, {"span_deg", {12, 12}}});
    ASSERT_EQ(calibrated["state"], "done") << calibrated.dump(2) << daemon.Log();
    const json first = calibrated["result"]["scene"]["reference"];
    ASSERT_TRUE(first.is_string()) << calibrated.dump();
    const json recorded =
        json::parse(ReadText(dir_ / "state" / first.get<std::string>() / "verification.json"));
    EXPECT_EQ(recorded["verdict"], "reference") << recorded.dump();
    EXPECT_EQ(recorded["features"].size(), 4u) << recorded.dump();
    const json bad = client.Call("verify", {{"target", "scene"}, {"views", 4}});
    EXPECT_NE(bad["error"]["message"].get<std::string>().find("unknown parameter \"views\""),
              std::string::npos)
        << bad.dump();
    const json same = RunSceneJob(client, check_params, "verify");
    ASSERT_EQ(same["state"], "done") << same.dump(2) << daemon.Log();
    const json& r = same["result"];
    EXPECT_EQ(r["verdict"], "ok") << r.dump(2);
    EXPECT_NEAR(r["factor"].get<double>(), 1.0, 0.2) << r.dump(2);
    EXPECT_LT(r["change"]["camera_turn_angle_deg"].get<double>(), 0.01) << r.dump(2);
    EXPECT_EQ(r["reference"], first);
    EXPECT_EQ(Result(client, "status")["pan_steps"], 0);  // back where it began
    // The check's report, with the reference before it in the history.
    ASSERT_TRUE(r["report_path"].is_string()) << r.dump();
    const std::string page = ReadText(r["report_path"].get<std::string>());
    for (const char* text : {"Check on the scene of the calibration of", "change factor",
                             "scene: reference", "pose 3: ", " features found again, "}) {
      EXPECT_NE(page.find(text), std::string::npos) << text;
    }
    EXPECT_EQ(daemon.Terminate(), 0);
  }
  // Bumped while off: turned 0.05 degree about the camera's x axis (its
  // centre where it was).
  const double a = calib::DegToRad(0.05);
  json bumped = config;
  bumped["sim"]["camera_from_robot"] = {
      {"R", {{1, 0, 0}, {0, std::cos(a), -std::sin(a)}, {0, std::sin(a), std::cos(a)}}},
      {"t",
       {0.0, 0.05 * std::cos(a) + 0.03 * std::sin(a), 0.05 * std::sin(a) - 0.03 * std::cos(a)}}};
  // A check by a daemon started anew on `head`: its result and the calibration.
  auto check_on = [&](const json& head) {
    TestDaemon daemon(dir_, head);
    RpcClient client(daemon.socket());
    Result(client, "subscribe", {{"topics", {"job"}}});
    const json end = RunSceneJob(client, check_params, "verify");
    EXPECT_EQ(end["state"], "done") << end.dump(2) << daemon.Log();
    json out = {{"check", end.value("result", json::object())},
                {"calibration", Result(client, "calibration.get")}};
    EXPECT_EQ(daemon.Terminate(), 0);
    return out;
  };
  const json turned = check_on(bumped)["check"];
  EXPECT_EQ(turned["verdict"], "changed") << turned.dump(2);
  const json& turn = turned["change"]["camera_turn_deg"];
  ExpectWithin3Sigma("the turn about x", turn[0][0], 0.05, turn[0][1]);
  ExpectWithin3Sigma("the turn about y", turn[1][0], 0, turn[1][1]);
  // Refocused: ku and kv 0.5% more.
  json refocused = config;
  refocused["sim"]["intrinsics"]["ku"] = 703.5;
  refocused["sim"]["intrinsics"]["kv"] = 703.5;
  const json got = check_on(refocused);
  const json& r = got["check"];
  EXPECT_EQ(r["verdict"], "changed") << r.dump(2);
  const json& calibration = got["calibration"];
  const double ku = calibration["intrinsics"]["ku"];
  // The change's sigma is the features' noise alone (0.005 px); their
  // positions on a magnified render also move by a little less than the
  // magnification (the blur is the sensor's, not the scene's): 1 to 2%.
  EXPECT_NEAR(r["change"]["ku"][0].get<double>(), 0.005 * ku, 0.1) << r.dump(2);
  EXPECT_NEAR(r["change"]["kv"][0].get<double>(),
              0.005 * calibration["intrinsics"]["kv"].get<double>(), 0.1)
      << r.dump(2);
}

// A scene where a fifth of the surfaces slides sideways: nearly every match
// still fits the solve (the motion looks like parallax), but the features
// seen at the start before the run are gone at the return, and the job
// fails saying so, the calibration left as it was.
TEST_F(DaemonTest, ASceneCalibrationRefusesAMovingScene) {
  json config = SceneConfig();
  config["sim"]["scene"]["moving_fraction"] = 0.2;
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  Result(client, "subscribe", {{"topics", {"job"}}});
  const json end =
      RunSceneJob(client, {{"target", "scene"}, {"grid", {3, 3}}, {"span_deg", {8, 8}}});
  EXPECT_EQ(end["state"], "failed") << end.dump();
  EXPECT_NE(end.dump().find("is something in the scene moving?"), std::string::npos) << end.dump();
  EXPECT_EQ(ErrorCode(client, "calibration.get"), protocol::kNotFound);
  EXPECT_EQ(Result(client, "status")["pan_steps"], 0);
}

// The unit loses its power in mid-session while the line stays up, in reset
// mode RD: it keeps no position, so status says to home it and a move is
// refused with the same words until a home; then a calibration is right.
TEST_F(DaemonTest, AUnitPowerCycledInRdMustBeHomedAndThenCalibrates) {
  const std::string link = (dir_ / "ptu").string();
  json config = SerialConfig(link, 1000);
  config["sim"]["firmware"] = {{"reset_on_power_up", false},
                               {"faults", {{"power_cycle_after", 60}, {"power_off_ms", 200}}}};
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  // The monitor's position queries count towards the 60 commands.
  json status;
  const auto end = std::chrono::steady_clock::now() + 20s;
  do {
    std::this_thread::sleep_for(100ms);
    status = Result(client, "status");
  } while (!status["fault"].is_string() && std::chrono::steady_clock::now() < end);
  ASSERT_TRUE(status["fault"].is_string()) << status.dump() << daemon.Log();
  const std::string fault = status["fault"];
  EXPECT_NE(fault.find("was power-cycled and did not home itself"), std::string::npos) << fault;
  EXPECT_EQ(status["state"], "fault");
  const json refused = client.Call("move", {{"pan_deg", 5}});
  ASSERT_TRUE(refused.contains("error")) << refused.dump();
  EXPECT_EQ(refused["error"]["code"], protocol::kMotorFault) << refused.dump();
  EXPECT_NE(refused["error"]["message"].get<std::string>().find("home the head"), std::string::npos)
      << refused.dump();
  Result(client, "home");
  EXPECT_TRUE(Result(client, "status")["fault"].is_null());
  Result(client, "subscribe", {{"topics", {"job"}}});
  const json done = RunJob(client);
  ASSERT_EQ(done["state"], "done") << done.dump(2) << daemon.Log();
  ExpectGroundTruth(done["result"]);
}

// stop during an 8 s reset: the unit finishes the reset first, but the
// daemon answers at once, and status never waits for the unit.
TEST_F(DaemonTest, StopDuringAResetAnswersAtOnceAndStatusNeverWaits) {
  const std::string link = (dir_ / "ptu").string();
  json config = SerialConfig(link, 1000);
  config["sim"]["firmware"] = {{"reset_s", 32}};  // 8 s at the tests' 4x
  TestDaemon daemon(dir_, config);
  RpcClient homer(daemon.socket()), client(daemon.socket());
  ASSERT_TRUE(homer.SendRaw(protocol::RequestLine(1, "home", json::object()) + "\n"));
  std::this_thread::sleep_for(500ms);
  using Clock = std::chrono::steady_clock;
  auto worst = Clock::duration::zero();
  for (int i = 0; i < 10; ++i) {
    const auto t0 = Clock::now();
    EXPECT_EQ(Result(client, "status")["busy_with"], "home");
    worst = std::max(worst, Clock::now() - t0);
    std::this_thread::sleep_for(50ms);
  }
  EXPECT_LT(worst, 100ms);
  const auto t0 = Clock::now();
  const json stopped = Result(client, "stop");
  EXPECT_LT(Clock::now() - t0, 1s) << stopped.dump();
  EXPECT_EQ(stopped["stopped"], true);
  const auto t1 = Clock::now();
  Result(client, "status");
  EXPECT_LT(Clock::now() - t1, 100ms);
  const auto homed = homer.ReadLine(20s);
  ASSERT_TRUE(homed.has_value());
  // The home was stopped (-32008), after the unit had finished its reset.
  EXPECT_EQ(json::parse(*homed)["error"]["code"], protocol::kCancelled) << *homed;
  EXPECT_EQ(Result(client, "status")["pan_steps"], 0);
}

TEST_F(DaemonTest, AnUnpluggedUnitIsDeviceGoneAndStatusStillAnswers) {
  const std::string link = (dir_ / "ptu").string();
  json config = SerialConfig(link, 300);
  config["sim"]["firmware"] = {{"faults", {{"hang_up_after", 40}}}};  // a few polls after start
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  json status;
  for (int i = 0; i < 50; ++i) {
    status = Result(client, "status");
    if (status["fault"].is_string()) break;
    std::this_thread::sleep_for(100ms);
  }
  EXPECT_EQ(status["state"], "fault") << status.dump();
  EXPECT_EQ(status["gone"], json::array({"pan_tilt"})) << status.dump();
  const json moved = client.Call("move", {{"pan_deg", 1}});
  ASSERT_TRUE(moved.contains("error")) << moved.dump();
  EXPECT_EQ(moved["error"]["code"], protocol::kDeviceGone) << moved.dump();
  EXPECT_EQ(Result(client, "status")["version"], "0.1.0");
}

TEST_F(DaemonTest, TheUnitHangsUpInTheMiddleOfAMoveAndComesBack) {
  const std::string link = (dir_ / "ptu").string();
  json config = SerialConfig(link, 300);
  // The move polls about 140 commands a second; it takes 3.1 s.
  config["sim"]["firmware"] = {{"faults", {{"hang_up_after", 80}, {"replug_after_ms", 500}}}};
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  const json moved = client.Call("move", {{"pan_steps", 24000}});
  ASSERT_TRUE(moved.contains("error")) << moved.dump();
  EXPECT_EQ(moved["error"]["code"], protocol::kDeviceGone) << moved.dump();
  // "hung up during PP", or "cannot open" if the monitor saw the hang-up first.
  EXPECT_NE(moved["error"]["message"].get<std::string>().find("the PTU at " + link),
            std::string::npos)
      << moved.dump();
  EXPECT_EQ(Result(client, "status")["version"], "0.1.0");
  // Until it is plugged back in, moves are device gone; then the daemon
  // finds it again, where it was, and moves it.
  json back;
  for (int i = 0; i < 100; ++i) {
    back = client.Call("move", {{"pan_steps", 0}});
    if (!back.contains("error")) break;
    EXPECT_EQ(back["error"]["code"], protocol::kDeviceGone) << back.dump();
    EXPECT_EQ(Result(client, "status")["version"], "0.1.0");
    std::this_thread::sleep_for(100ms);
  }
  ASSERT_TRUE(back.contains("result")) << back.dump();
  EXPECT_EQ(back["result"]["pan_steps"], 0) << back.dump();
  EXPECT_EQ(Result(client, "status")["state"], "idle");
}

TEST_F(DaemonTest, AnOversizedLineClosesOnlyItsConnection) {
  TestDaemon daemon(dir_, Config());
  RpcClient bad(daemon.socket());
  RpcClient good(daemon.socket());
  std::string huge =
      "{\"jsonrpc\": \"2.0\", \"id\": 1, \"method\": \"status\", \"params\": {\"x\": \"";
  huge += std::string(protocol::kMaxLineBytes + 10, 'a');
  bad.SendRaw(huge);
  auto reply = bad.ReadLine(5s);
  ASSERT_TRUE(reply.has_value());
  EXPECT_EQ(json::parse(*reply)["error"]["code"], protocol::kInvalidRequest);
  EXPECT_FALSE(bad.ReadLine(2s).has_value());  // closed
  EXPECT_EQ(Result(good, "status")["state"], "idle");
}

TEST_F(DaemonTest, BadInputGetsTheRightErrorAndTheDaemonServesOthers) {
  TestDaemon daemon(dir_, Config());
  RpcClient bad(daemon.socket());
  RpcClient good(daemon.socket());
  auto reply = [&](const std::string& line) {
    bad.SendRaw(line + "\n");
    auto r = bad.ReadLine(5s);
    return r ? json::parse(*r, nullptr, false) : json("no reply");
  };
  struct Case {
    std::string name, line;
    int code;
  };
  std::string deep =
      "{\"jsonrpc\": \"2.0\", \"id\": 9, \"method\": \"status\", \"params\": {\"x\": ";
  deep += std::string(10000, '[') + std::string(10000, ']') + "}}";
  const std::vector<Case> cases = {
      {"invalid UTF-8",
       "{\"jsonrpc\": \"2.0\", \"id\": 1, \"method\": \"st\xff\xfe"
       "atus\"}",
       protocol::kParseError},
      {"truncated", "{\"jsonrpc\": \"2.0\", \"id\": 2, \"meth", protocol::kParseError},
      {"deep nesting", deep, protocol::kInvalidRequest},
      // Beyond a double: not a number JSON can carry here.
      {"huge number",
       R"({"jsonrpc": "2.0", "id": 3, "method": "move", "params": {"pan_deg": 1e400}})",
       protocol::kParseError},
      {"huge integer",
       R"({"jsonrpc": "2.0", "id": 4, "method": "move", "params": {"pan_steps": 123456789012345678901234567890}})",
       protocol::kInvalidParams},
      {"NaN", R"({"jsonrpc": "2.0", "id": 5, "method": "move", "params": {"pan_deg": NaN}})",
       protocol::kParseError},
      {"Infinity",
       R"({"jsonrpc": "2.0", "id": 6, "method": "move", "params": {"tilt_deg": -Infinity}})",
       protocol::kParseError},
      {"wrong type", R"({"jsonrpc": "2.0", "id": 7, "method": "job.get", "params": {"job": "1"}})",
       protocol::kInvalidParams},
      {"wrong type of params", R"({"jsonrpc": "2.0", "id": 8, "method": "status", "params": [1]})",
       protocol::kInvalidParams},
      {"unknown member",
       R"({"jsonrpc": "2.0", "id": 10, "method": "home", "params": {"now": true}})",
       protocol::kInvalidParams},
      {"batch", R"([{"jsonrpc": "2.0", "id": 11, "method": "status"}])", protocol::kInvalidRequest},
      {"empty line", "", protocol::kParseError},
      {"not an object", "42", protocol::kInvalidRequest},
      {"no version", R"({"id": 12, "method": "status"})", protocol::kInvalidRequest},
      {"method not a string", R"({"jsonrpc": "2.0", "id": 13, "method": 7})",
       protocol::kInvalidRequest},
  };
  for (const Case& c : cases) {
    const json r = reply(c.line);
    ASSERT_TRUE(r.is_object()) << c.name << ": " << r.dump();
    EXPECT_EQ(r["error"]["code"], c.code) << c.name << ": " << r.dump();
    EXPECT_FALSE(r["error"]["message"].get<std::string>().empty()) << c.name;
    EXPECT_EQ(Result(good, "status")["state"], "idle") << "after " << c.name;
  }
  // The connection that sent all this still works.
  EXPECT_EQ(Result(bad, "status")["state"], "idle");
}

// 64 clients calling status and subscribed to every topic while a
// calibration runs: no reply lost or out of order, memory bounded, the
// calibration as good as alone. Prints the figures.
TEST_F(DaemonTest, SixtyFourClientsDuringACalibration) {
  json config = Config();
  config["server"] = {{"max_clients", 65}};  // the 64 and the one that runs the job
  TestDaemon daemon(dir_, config);
  RpcClient runner(daemon.socket());
  Result(runner, "subscribe", {{"topics", {"job"}}});
  const long rss_before = daemon.PeakRssKib();
  constexpr int kClients = 64;
  std::atomic<bool> stop{false};
  std::vector<std::vector<double>> latency(kClients);
  std::vector<int> lost(kClients, 0), disorder(kClients, 0), events(kClients, 0);
  std::vector<std::thread> threads;
  for (int i = 0; i < kClients; ++i) {
    threads.emplace_back([&, i] {
      RpcClient c(daemon.socket());
      c.Call("subscribe", {{"topics", {"position", "job", "log"}}});
      while (!stop) {
        const auto t0 = std::chrono::steady_clock::now();
        const json r = c.Call("status", json::object(), 10s);
        if (!r.contains("result")) ++lost[static_cast<size_t>(i)];
        latency[static_cast<size_t>(i)].push_back(
            std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0)
                .count());
        std::this_thread::sleep_for(10ms);
      }
      disorder[static_cast<size_t>(i)] = c.out_of_order();
    });
  }
  const auto t0 = std::chrono::steady_clock::now();
  const json end = RunJob(runner);
  const double job_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  stop = true;
  for (auto& t : threads) t.join();
  ASSERT_EQ(end["state"], "done") << end.dump();
  ExpectGroundTruth(end["result"]);
  std::vector<double> all;
  for (const auto& l : latency) all.insert(all.end(), l.begin(), l.end());
  std::sort(all.begin(), all.end());
  ASSERT_FALSE(all.empty());
  int lost_total = 0, disorder_total = 0;
  for (int i = 0; i < kClients; ++i) {
    lost_total += lost[static_cast<size_t>(i)];
    disorder_total += disorder[static_cast<size_t>(i)];
  }
  EXPECT_EQ(lost_total, 0);
  EXPECT_EQ(disorder_total, 0);
  const long rss = daemon.PeakRssKib();
  EXPECT_LT(rss, 1024 * 1024) << "peak memory " << rss << " KiB";
  std::printf(
      "64 clients during a %.2f s calibration: %zu status replies (%.0f/s), latency p50 %.0f us, "
      "p99 %.0f us, max %.0f us; daemon peak memory %ld KiB (%ld before)\n",
      job_s, all.size(), static_cast<double>(all.size()) / job_s, all[all.size() / 2],
      all[all.size() * 99 / 100], all.back(), rss, rss_before);
}

TEST_F(DaemonTest, KillNineDuringARunLeavesTheCalibrationWhole) {
  json config = Config();
  std::string first;
  auto daemon = std::make_unique<TestDaemon>(dir_, config);
  {
    RpcClient client(daemon->socket());
    Result(client, "subscribe", {{"topics", {"job"}}});
    ASSERT_EQ(RunJob(client)["state"], "done");
    first = Result(client, "calibration.get")["created"];
  }
  // Kill it at different moments of the run's last steps, where it writes.
  for (int delay_ms : {0, 20, 60, 120}) {
    {
      RpcClient client(daemon->socket());
      Result(client, "subscribe", {{"topics", {"job"}}});
      Result(client, "calibrate");
      ASSERT_TRUE(client.WaitEvent("job", [](const json& e) {
        return e["step"]["what"].get<std::string>().rfind("saving", 0) == 0;
      }));
      std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
      EXPECT_EQ(daemon->Signal(SIGKILL), 128 + SIGKILL);
    }
    daemon = std::make_unique<TestDaemon>(dir_, config);
    RpcClient client(daemon->socket());
    const json current = client.Call("calibration.get");
    ASSERT_TRUE(current.contains("result"))
        << "after kill -9 at +" << delay_ms << " ms: " << current.dump();
    EXPECT_EQ(current["result"]["format"], "pthead-calibration/1");
    EXPECT_GE(current["result"]["created"].get<std::string>(), first);
    for (const auto& entry : fs::directory_iterator(dir_ / "state")) {
      EXPECT_NE(entry.path().filename().string()[0], '.')
          << "a temporary file survived: " << entry.path();
    }
    // A session's report is written with it: whole, or not there at all.
    for (const auto& session : fs::directory_iterator(dir_ / "state" / "sessions")) {
      const fs::path report = session.path() / "report";
      if (fs::exists(report)) {
        EXPECT_TRUE(fs::exists(report / "index.html"))
            << "after kill -9 at +" << delay_ms << " ms: a report without its index: " << report;
      }
    }
  }
}

TEST_F(DaemonTest, AStorageFailureFailsTheJobAndKeepsTheCalibration) {
  TestDaemon daemon(dir_, Config());
  RpcClient client(daemon.socket());
  Result(client, "subscribe", {{"topics", {"job"}}});
  ASSERT_EQ(RunJob(client)["state"], "done");
  const std::string created = Result(client, "calibration.get")["created"];
  // The sessions folder is gone, and a file stands in its way.
  fs::remove_all(dir_ / "state" / "sessions");
  std::ofstream(dir_ / "state" / "sessions") << "in the way";
  const json failed = RunJob(client);
  EXPECT_EQ(failed["state"], "failed");
  EXPECT_EQ(failed["error"]["code"], protocol::kStorageError) << failed.dump();
  EXPECT_EQ(Result(client, "calibration.get")["created"], created);
  EXPECT_EQ(Result(client, "status")["pan_steps"], 0);  // returned
}

TEST_F(DaemonTest, AtMostMaxClients) {
  json config = Config();
  config["server"] = {{"max_clients", 2}};
  TestDaemon daemon(dir_, config);
  auto first = std::make_unique<RpcClient>(daemon.socket());
  RpcClient second(daemon.socket());
  EXPECT_EQ(Result(second, "status")["clients"], 2);  // second's request follows its accept
  RpcClient third(daemon.socket());
  auto refused = third.ReadLine(5s);
  ASSERT_TRUE(refused.has_value());
  EXPECT_EQ(json::parse(*refused)["error"]["code"], protocol::kBusy);
  EXPECT_EQ(json::parse(*refused)["error"]["data"]["error"], "busy") << *refused;
  EXPECT_FALSE(third.ReadLine(2s).has_value());  // closed
  first.reset();
  std::this_thread::sleep_for(200ms);
  RpcClient fourth(daemon.socket());
  EXPECT_EQ(Result(fourth, "status")["state"], "idle");
  EXPECT_EQ(Result(second, "status")["clients"], 2);
}

TEST_F(DaemonTest, AClientThatNeverReadsIsDroppedAndOthersAreServed) {
  json config = Config();
  config["server"] = {{"max_queued_kib", 64}};
  TestDaemon daemon(dir_, config);
  RpcClient deaf(daemon.socket());
  RpcClient other(daemon.socket());
  // 20000 status requests, about 8 MB of replies, none of them read.
  std::string burst;
  for (int i = 0; i < 20000; ++i) {
    burst += protocol::RequestLine(i, "status", json::object()) + "\n";
  }
  std::thread sender([&] { deaf.SendRaw(burst); });
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(Result(other, "status")["state"], "idle");
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 2s);
  sender.join();
  // The daemon gave up on it: reading now finds the end after what was queued.
  bool closed = false;
  for (int i = 0; i < 100000 && !closed; ++i) closed = !deaf.ReadLine(5s).has_value();
  EXPECT_TRUE(closed);
  EXPECT_NE(daemon.Log().find("reads too slowly"), std::string::npos);
  EXPECT_EQ(Result(other, "status")["clients"], 1);
}

// 60 clients each send 64 KiB of calibration.get lines (some 15 KB of reply
// each) and never read: a stop from another client still answers within
// its documented second (it took up to 2.07 s when every complete line of
// a read was served at once).
TEST_F(DaemonTest, AStopIsServedWithinASecondThroughAFloodOfUnreadRequests) {
  TestDaemon daemon(dir_, Config());
  {
    RpcClient client(daemon.socket());
    Result(client, "subscribe", {{"topics", {"job"}}});
    ASSERT_EQ(RunJob(client)["state"], "done");
  }
  std::string burst;
  for (int i = 0; burst.size() < 65536; ++i) {
    burst += protocol::RequestLine(i, "calibration.get", json::object()) + "\n";
  }
  std::vector<std::unique_ptr<RpcClient>> flood;
  for (int k = 0; k < 60; ++k) {
    flood.push_back(std::make_unique<RpcClient>(daemon.socket()));
    ASSERT_TRUE(flood.back()->connected());
  }
  RpcClient stopper(daemon.socket());
  ASSERT_TRUE(stopper.connected());
  double worst_s = 0;
  for (int round = 0; round < 3; ++round) {
    for (auto& c : flood) {
      ::fcntl(c->fd(), F_SETFL, O_NONBLOCK);  // what the kernel takes; the rest is dropped
      (void)::send(c->fd(), burst.data(), burst.size(), MSG_NOSIGNAL);
    }
    const auto t0 = std::chrono::steady_clock::now();
    const json r = stopper.Call("stop", json::object(), 10s);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_TRUE(r.contains("result")) << r.dump();
    worst_s = std::max(worst_s, s);
  }
  std::cout << "stop through the flood: worst " << worst_s << " s" << std::endl;
#if defined(__SANITIZE_THREAD__) || defined(__SANITIZE_ADDRESS__)
  // A sanitizer slows the daemon's every line some tenfold (2.4 s under
  // ThreadSanitizer on a loaded machine); the old server, which served a
  // read's every line at once, took 2.95 s without one.
  EXPECT_LT(worst_s, 10.0);
#else
  EXPECT_LT(worst_s, 1.0);  // docs/protocol.md: a stop answers within a second
#endif
  EXPECT_EQ(Result(stopper, "status")["state"], "idle");
}

// What a peer with other credentials gets: the code of each call (0 for a
// result), or -1 when it cannot connect. Forks a child that drops to `uid`
// with `groups`; needs root.
std::vector<int> CallsAs(const std::string& socket, uid_t uid, std::vector<gid_t> groups,
                         const std::vector<std::string>& methods) {
  int fds[2];
  if (::pipe(fds) != 0) return {};
  const pid_t child = ::fork();
  if (child == 0) {
    ::close(fds[0]);
    std::vector<int> codes;
    if (::setgroups(groups.size(), groups.data()) == 0 && ::setgid(groups.front()) == 0 &&
        ::setuid(uid) == 0) {
      RpcClient c(socket);
      for (const std::string& m : methods) {
        if (!c.connected()) {
          codes.push_back(-1);
          continue;
        }
        const json r = c.Call(m, m == "move" ? json{{"pan_deg", 1}} : json::object(), 5s);
        codes.push_back(r.contains("error") ? r["error"]["code"].get<int>() : 0);
      }
    }
    const std::string out = json(codes).dump();
    (void)!::write(fds[1], out.data(), out.size());
    ::_exit(0);
  }
  ::close(fds[1]);
  std::string out;
  char buf[256];
  ssize_t n;
  while ((n = ::read(fds[0], buf, sizeof buf)) > 0) out.append(buf, static_cast<size_t>(n));
  ::close(fds[0]);
  ::waitpid(child, nullptr, 0);
  json j = json::parse(out, nullptr, false);
  return j.is_array() ? j.get<std::vector<int>>() : std::vector<int>{};
}

TEST_F(DaemonTest, TheSocketsGroupAndTheReadOnlyGroup) {
  if (::geteuid() != 0) GTEST_SKIP() << "needs root to act as other users";
  json config = Config();
  config["server"] = {{"socket_group", "dialout"}, {"readonly_group", "video"}};
  TestDaemon daemon(dir_, config);
  struct stat st {};
  ASSERT_EQ(::stat(daemon.socket().c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0660u);
  EXPECT_EQ(st.st_gid, 20u);  // dialout
  const uid_t nobody = 65534;
  const std::vector<std::string> methods = {
      "status", "calibration.get", "subscribe", "move", "home", "stop"};
  // In the socket's group: everything (calibration.get: none yet; subscribe
  // without topics: bad params).
  EXPECT_EQ(CallsAs(daemon.socket(), nobody, {20}, methods),
            (std::vector<int>{0, protocol::kNotFound, protocol::kInvalidParams, 0, 0, 0}));
  // Also in the read-only group: reading only.
  std::vector<std::string> writes = methods;
  writes.push_back("calibrate");
  writes.push_back("capture");
  EXPECT_EQ(CallsAs(daemon.socket(), nobody, {20, 44}, writes),
            (std::vector<int>{0, protocol::kNotFound, protocol::kInvalidParams,
                              protocol::kForbidden, protocol::kForbidden, protocol::kForbidden,
                              protocol::kForbidden, protocol::kForbidden}));
  // In neither: the socket's mode keeps it out.
  EXPECT_EQ(CallsAs(daemon.socket(), nobody, {65534}, {"status"}), (std::vector<int>{-1}));
  EXPECT_NE(daemon.Log().find("client connected: pid"), std::string::npos);
  EXPECT_NE(daemon.Log().find("uid 65534"), std::string::npos);
}

// `n` connections held by a child that drops to `uid` with `groups`: each
// sends `method` and gets its code (0 for a result, -1 for no answer or no
// connection); they stay open until the object goes. Needs root.
class HeldAs {
 public:
  HeldAs(const std::string& socket, uid_t uid, std::vector<gid_t> groups, int n,
         const std::string& method = "status") {
    int out[2], hold[2];
    if (::pipe(out) != 0 || ::pipe(hold) != 0) return;
    child_ = ::fork();
    if (child_ == 0) {
      ::close(out[0]);
      ::close(hold[1]);
      std::vector<int> codes;
      std::vector<std::unique_ptr<RpcClient>> clients;
      if (::setgroups(groups.size(), groups.data()) == 0 && ::setgid(groups.front()) == 0 &&
          ::setuid(uid) == 0) {
        for (int i = 0; i < n; ++i) {
          clients.push_back(std::make_unique<RpcClient>(socket));
          const json r = clients.back()->Call(method, json::object(), 3s);
          codes.push_back(r.contains("error")    ? r["error"]["code"].get<int>()
                          : r.contains("result") ? 0
                                                 : -1);
        }
      }
      const std::string text = json(codes).dump() + "\n";
      (void)!::write(out[1], text.data(), text.size());
      char byte;
      (void)!::read(hold[0], &byte, 1);  // until the parent lets go
      ::_exit(0);
    }
    ::close(out[1]);
    ::close(hold[0]);
    release_ = hold[1];
    std::string text;
    char buf[256];
    ssize_t got;
    while (text.find('\n') == std::string::npos && (got = ::read(out[0], buf, sizeof buf)) > 0) {
      text.append(buf, static_cast<size_t>(got));
    }
    ::close(out[0]);
    json j = json::parse(text, nullptr, false);
    if (j.is_array()) codes_ = j.get<std::vector<int>>();
  }
  ~HeldAs() {
    if (release_ >= 0) ::close(release_);
    if (child_ > 0) ::waitpid(child_, nullptr, 0);
  }
  HeldAs(const HeldAs&) = delete;
  HeldAs& operator=(const HeldAs&) = delete;
  [[nodiscard]] const std::vector<int>& codes() const { return codes_; }

 private:
  pid_t child_ = -1;
  int release_ = -1;
  std::vector<int> codes_;
};

TEST_F(DaemonTest, ReadOnlyUsersCannotLockOthersOutAndAStopAlwaysGetsThrough) {
  if (::geteuid() != 0) GTEST_SKIP() << "needs root to act as other users";
  json config = Config();
  config["server"] = {{"socket_group", "dialout"},
                      {"readonly_group", "video"},
                      {"max_clients", 6},
                      {"max_clients_per_user", 3},
                      {"reserved_clients", 2}};
  TestDaemon daemon(dir_, config);
  constexpr int kBusy = protocol::kBusy;
  // One read-only user: three at most.
  HeldAs first(daemon.socket(), 65534, {20, 44}, 5);
  EXPECT_EQ(first.codes(), (std::vector<int>{0, 0, 0, kBusy, kBusy}));
  EXPECT_NE(daemon.Log().find("too many clients from uid 65534 (3, server.max_clients_per_user)"),
            std::string::npos);
  // Read-only users together: four of six; the last two are kept.
  HeldAs second(daemon.socket(), 65533, {20, 44}, 3);
  EXPECT_EQ(second.codes(), (std::vector<int>{0, kBusy, kBusy}));
  EXPECT_NE(daemon.Log().find("the last 2 places are kept for clients that may move the head"),
            std::string::npos);
  // Which a writer and root still get.
  HeldAs writer(daemon.socket(), 65532, {20}, 1);
  EXPECT_EQ(writer.codes(), (std::vector<int>{0}));
  RpcClient root(daemon.socket());
  EXPECT_EQ(Result(root, "status")["clients"], 6);
  // Full: a request is refused with its own id and the reason, then closed...
  RpcClient over(daemon.socket());
  const json refused = over.Call("status", json::object(), 5s);
  EXPECT_EQ(refused["id"], 1) << refused.dump();
  EXPECT_EQ(refused["error"]["code"], kBusy);
  EXPECT_EQ(refused["error"]["message"], "too many clients (6); try again later");
  EXPECT_EQ(refused["error"]["data"]["error"], "busy");
  EXPECT_FALSE(over.ReadLine(2s).has_value());
  // ...but a stop is served, to whoever may stop the head.
  RpcClient stopper(daemon.socket());
  const json stopped = stopper.Call("stop", json::object(), 5s);
  EXPECT_EQ(stopped["result"]["stopped"], true) << stopped.dump();
  HeldAs read_only_stop(daemon.socket(), 65531, {20, 44}, 1, "stop");
  EXPECT_EQ(read_only_stop.codes(), (std::vector<int>{protocol::kForbidden}));
  EXPECT_EQ(Result(root, "status")["clients"], 6);
}

TEST_F(DaemonTest, AHalfSentLineIsClosedAfterTheLineTimeout) {
  json config = Config();
  config["server"] = {{"line_timeout_ms", 500}};
  TestDaemon daemon(dir_, config);
  RpcClient idle(daemon.socket());  // idle between lines: kept
  RpcClient slow(daemon.socket());
  const auto t0 = std::chrono::steady_clock::now();
  std::string line = R"({"jsonrpc": "2.0", "id": 1, "method": "status"})";
  std::optional<std::string> answer;
  for (size_t i = 0; i < line.size() && !answer; ++i) {  // a byte every 50 ms
    slow.SendRaw(line.substr(i, 1));
    answer = slow.ReadLine(50ms);
  }
  ASSERT_TRUE(answer.has_value()) << "the half-sent line was kept for 2.4 s";
  const auto waited = std::chrono::steady_clock::now() - t0;
  EXPECT_GE(waited, 450ms);
  EXPECT_LT(waited, 1500ms);
  const json error = json::parse(*answer);
  EXPECT_EQ(error["error"]["code"], protocol::kInvalidRequest);
  EXPECT_EQ(error["error"]["message"],
            "the request line was not finished within 500 ms; the connection is closed");
  EXPECT_FALSE(slow.ReadLine(2s).has_value());  // closed
  std::this_thread::sleep_for(600ms);
  EXPECT_EQ(Result(idle, "status")["clients"], 1);
}

// systemd's side: a notify socket of our own, a watchdog, and socket
// activation through systemd-socket-activate.
TEST_F(DaemonTest, TellsSystemdAndTakesItsSocket) {
  const std::string notify = (dir_ / "notify").string();
  const int fd = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::strncpy(addr.sun_path, notify.c_str(), sizeof addr.sun_path - 1);
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
  json config = Config();
  const std::string activated = (dir_ / "activated.sock").string();
  config["socket"] = activated;
  auto daemon = std::make_unique<Daemon>(
      dir_, config, std::string(PTHEAD_BIN_DIR) + "/ptheadd",
      // It passes on only the environment it is told to.
      std::vector<std::string>{"systemd-socket-activate", "-l", activated, "-E",
                               "NOTIFY_SOCKET=" + notify, "-E", "WATCHDOG_USEC=200000"});
  ASSERT_EQ(daemon->error(), "");  // it answered on the socket systemd-socket-activate made
  RpcClient client(activated);
  EXPECT_EQ(Result(client, "status")["state"], "idle");
  std::this_thread::sleep_for(500ms);  // a few watchdog periods
  EXPECT_EQ(daemon->Terminate(), 0);
  std::string all;
  char buf[4096];
  for (;;) {
    const ssize_t n = ::recv(fd, buf, sizeof buf, MSG_DONTWAIT);
    if (n <= 0) break;
    all.append(buf, static_cast<size_t>(n));
    all += '\n';
  }
  ::close(fd);
  EXPECT_NE(all.find("READY=1"), std::string::npos) << all;
  EXPECT_NE(all.find("STATUS=idle, pan 0 tilt 0 steps, not calibrated"), std::string::npos) << all;
  EXPECT_NE(all.find("WATCHDOG=1"), std::string::npos) << all;
  EXPECT_NE(all.find("STOPPING=1"), std::string::npos) << all;
  EXPECT_NE(daemon->Log().find("serving on the socket systemd passed"), std::string::npos);
}

TEST_F(DaemonTest, SigtermDuringAJobHaltsAndExitsCleanly) {
  TestDaemon daemon(dir_, Config());
  RpcClient client(daemon.socket());
  Result(client, "subscribe", {{"topics", {"job"}}});
  Result(client, "calibrate");
  ASSERT_TRUE(client.WaitEvent("job", [&](const json& e) {
    return e["step"]["what"].get<std::string>().rfind("moving to view 1", 0) == 0;
  }));
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(daemon.Terminate(), 0);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 5s);
  EXPECT_FALSE(fs::exists(dir_ / "state" / "calibration.json"));
  EXPECT_FALSE(fs::exists(dir_ / "ptheadd.sock"));
}

// No file that a failed save began is left: no temporary, no partial session.
void ExpectNoLeftovers(const fs::path& state, size_t sessions) {
  for (const auto& entry : fs::recursive_directory_iterator(state)) {
    EXPECT_NE(entry.path().filename().string()[0], '.') << "a temporary survived: " << entry.path();
  }
  size_t n = 0;
  for (const auto& session : fs::directory_iterator(state / "sessions")) {
    EXPECT_TRUE(fs::exists(session.path() / "session.json"))
        << "a partial session: " << session.path();
    ++n;
  }
  EXPECT_EQ(n, sessions);
}

TEST_F(DaemonTest, AFullOrReadOnlyDiskFailsTheJobAndKeepsTheCalibration) {
  const fs::path state = dir_ / "state";
  SmallDisk disk(state, 32);
  if (!disk.why_not().empty()) GTEST_SKIP() << disk.why_not();
  json config = Config();
  auto daemon = std::make_unique<TestDaemon>(dir_, config);
  std::string created;
  {
    RpcClient client(daemon->socket());
    Result(client, "subscribe", {{"topics", {"job"}}});
    ASSERT_EQ(RunJob(client)["state"], "done");
    created = Result(client, "calibration.get")["created"];
    // The job fails at saving, with the system's words; the calibration
    // stays current and the head returns.
    auto expect_storage_failure = [&](const std::string& words) {
      const json failed = RunJob(client);
      EXPECT_EQ(failed["state"], "failed");
      EXPECT_EQ(failed["error"]["code"], protocol::kStorageError) << failed.dump();
      EXPECT_NE(failed["error"]["message"].get<std::string>().find(words), std::string::npos)
          << failed.dump();
      EXPECT_EQ(Result(client, "calibration.get")["created"], created);
      EXPECT_EQ(Result(client, "status")["pan_steps"], 0);
    };

    // Full.
    disk.Fill();
    expect_storage_failure("No space left on device");
    EXPECT_EQ(ErrorCode(client, "capture", {{"path", "full.png"}}), protocol::kStorageError);
    ExpectNoLeftovers(state, 1);
    // Room again: it works again.
    disk.Unfill();
    ASSERT_EQ(RunJob(client)["state"], "done");
    created = Result(client, "calibration.get")["created"];

    // Read-only.
    ASSERT_TRUE(disk.ReadOnly(true)) << std::strerror(errno);
    expect_storage_failure("Read-only file system");
  }
  // It starts on a read-only disk too, with the calibration it had.
  EXPECT_EQ(daemon->Terminate(), 0);
  daemon = std::make_unique<TestDaemon>(dir_, config);
  RpcClient client(daemon->socket());
  EXPECT_EQ(Result(client, "calibration.get")["created"], created);
  EXPECT_EQ(ErrorCode(client, "capture"), protocol::kStorageError);
  ASSERT_TRUE(disk.ReadOnly(false)) << std::strerror(errno);
  ExpectNoLeftovers(state, 2);
}

TEST_F(DaemonTest, DroppedFramesDoNotHurtTheCalibration) {
  json config = Config();
  config["sim"]["camera"]["faults"] = {{"drop_every", 2}};
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  Result(client, "subscribe", {{"topics", {"job"}}});
  const json end = RunJob(client);
  ASSERT_EQ(end["state"], "done") << end.dump();
  EXPECT_LT(end["result"]["rms_px"].get<double>(), 0.1);
  ExpectGroundTruth(end["result"]);
}

TEST_F(DaemonTest, AnUnpluggedCameraIsDeviceGoneAndStatusStillAnswers) {
  json config = Config();
  config["sim"]["camera"]["faults"] = {{"unplug_after_frames", 1}};  // view 1 only
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  Result(client, "subscribe", {{"topics", {"job"}}});
  const json failed = RunJob(client);
  EXPECT_EQ(failed["state"], "failed");
  EXPECT_EQ(failed["error"]["code"], protocol::kDeviceGone) << failed.dump();
  const std::string message = failed["error"]["message"];
  EXPECT_NE(message.find("capturing view 1 (2 of 3)"), std::string::npos) << message;
  EXPECT_NE(message.find("unplugged"), std::string::npos) << message;
  const json status = Result(client, "status");
  EXPECT_EQ(status["pan_steps"], 0);  // returned
  EXPECT_EQ(status["tilt_steps"], 0);
  EXPECT_EQ(status["state"], "fault") << status.dump();
  EXPECT_EQ(status["gone"], json::array({"camera"})) << status.dump();
  EXPECT_NE(status["fault"].get<std::string>().find("the camera is gone: "), std::string::npos)
      << status.dump();
  EXPECT_EQ(ErrorCode(client, "capture"), protocol::kDeviceGone);
  EXPECT_FALSE(fs::exists(dir_ / "state" / "calibration.json"));
}

TEST_F(DaemonTest, ACameraPluggedBackInIsOpenedAgainAndCalibrates) {
  json config = Config();
  // Plugged back in 4 s after: after the failed job has returned the head,
  // even on a loaded host (1.5 s was not, beside a sanitizer build).
  config["sim"]["camera"]["faults"] = {{"unplug_after_frames", 1}, {"replug_after_ms", 4000}};
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  Result(client, "subscribe", {{"topics", {"job"}}});
  const json failed = RunJob(client);
  EXPECT_EQ(failed["error"]["code"], protocol::kDeviceGone) << failed.dump();
  EXPECT_EQ(Result(client, "status")["gone"], json::array({"camera"}));
  json status;
  for (int i = 0; i < 80; ++i) {
    status = Result(client, "status");
    if (status["gone"].empty()) break;
    std::this_thread::sleep_for(100ms);
  }
  ASSERT_TRUE(status["gone"].empty()) << status.dump();
  EXPECT_EQ(status["state"], "idle") << status.dump();
  EXPECT_TRUE(status["fault"].is_null()) << status.dump();
  const json end = RunJob(client);
  ASSERT_EQ(end["state"], "done") << end.dump();
  ExpectGroundTruth(end["result"]);
}

TEST_F(DaemonTest, AClientThatLeavesInTheMiddleOfAJobDoesNotStopIt) {
  TestDaemon daemon(dir_, Config());
  int job = 0;
  {
    RpcClient leaving(daemon.socket());
    Result(leaving, "subscribe", {{"topics", {"job", "position", "log"}}});
    job = Result(leaving, "calibrate")["job"];
    ASSERT_TRUE(leaving.WaitEvent("job", [](const json& e) {
      return e["step"]["what"].get<std::string>().rfind("moving to view 1", 0) == 0;
    }));
  }  // gone, with events on their way to it
  RpcClient other(daemon.socket());
  json state;
  for (int i = 0; i < 300; ++i) {
    state = Result(other, "job.get", {{"job", job}});
    if (state["state"] != "running") break;
    std::this_thread::sleep_for(50ms);
  }
  EXPECT_EQ(state["state"], "done") << state.dump();
  EXPECT_TRUE(Result(other, "calibration.get")["format"] == "pthead-calibration/1");
  EXPECT_EQ(Result(other, "status")["state"], "idle");
}

TEST_F(DaemonTest, SigtermDuringAMoveHaltsTheMotorsAndExitsCleanly) {
  TestDaemon daemon(dir_, Config());
  RpcClient client(daemon.socket());
  Result(client, "subscribe", {{"topics", {"position"}}});
  // 12 500 steps: about 1.6 s at four times the unit's speed.
  Result(client, "move", {{"pan_steps", 12500}, {"wait", false}});
  ASSERT_TRUE(client.WaitEvent("position", [](const json& e) {
    return e["moving"] == true && e["pan_steps"].get<long>() > 500;
  }));
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(daemon.Terminate(), 0);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 5s);
  const std::string log = daemon.Log();
  const size_t at = log.find("the motors are halted at pan ");
  ASSERT_NE(at, std::string::npos) << log;
  const long pan = std::stol(log.substr(at + std::strlen("the motors are halted at pan ")));
  EXPECT_GT(pan, 500);
  EXPECT_LT(pan, 12500);  // halted short of the target
  EXPECT_FALSE(fs::exists(dir_ / "ptheadd.sock"));
}

TEST_F(DaemonTest, CapturePathsStayInTheCapturesFolder) {
  TestDaemon daemon(dir_, Config());
  RpcClient client(daemon.socket());
  const fs::path outside = dir_ / "outside";
  fs::create_directories(outside);
  const fs::path captures = dir_ / "state" / "captures";
  fs::create_directory_symlink(outside, captures / "out");
  fs::create_symlink(outside / "x.png", captures / "link.png");
  // A session's images and the state folder's own files are not a capture's.
  fs::create_directories(dir_ / "state" / "sessions" / "s1");
  std::ofstream(dir_ / "state" / "sessions" / "s1" / "view-0.png") << "mine";
  const std::string long_name(300, 'a');
  for (const std::string& path : std::vector<std::string>{
           "out/x.png", "link.png", "../../outside/x.png", (outside / "x.png").string(), "x.txt",
           "../x.png", "a/../../x.png",
           (dir_ / "state" / "sessions" / "s1" / "view-0.png").string(),
           (dir_ / "state" / "y.png").string(), long_name + ".png", std::string("a\0b.png", 7)}) {
    const json r = client.Call("capture", {{"path", path}});
    ASSERT_TRUE(r.contains("error")) << path << ": " << r.dump();
    EXPECT_EQ(r["error"]["code"], protocol::kInvalidParams) << path << ": " << r.dump();
  }
  EXPECT_TRUE(fs::is_empty(outside));
  EXPECT_FALSE(fs::exists(dir_ / "state" / "x.png"));
  EXPECT_FALSE(fs::exists(dir_ / "state" / "y.png"));
  std::ifstream kept(dir_ / "state" / "sessions" / "s1" / "view-0.png");
  EXPECT_EQ(std::string(std::istreambuf_iterator<char>(kept), {}), "mine");
  EXPECT_NE(client.Call("capture", {{"path", long_name + ".png"}})["error"]["message"]
                .get<std::string>()
                .find("too long"),
            std::string::npos);
  // Inside, through a symlink that stays inside, is fine.
  fs::create_directory_symlink(captures / "real", captures / "alias");
  fs::create_directories(captures / "real");
  const json saved = Result(client, "capture", {{"path", "alias/y.png"}});
  EXPECT_TRUE(fs::exists(captures / "real" / "y.png")) << saved.dump();
}

// Reliability III (issue 34): what a careful or a hostile local user tries.

// A kill -9 right after `calibrate` answered: the number it gave is on disk
// already, and never names a second job (three in a row all got job 2).
TEST_F(DaemonTest, AJobNumberIsNeverGivenTwiceAfterAKillNine) {
  json config = Config();
  std::set<int> given;
  for (int k = 0; k < 3; ++k) {
    TestDaemon daemon(dir_, config);
    RpcClient client(daemon.socket());
    const json started = Result(client, "calibrate");
    ASSERT_TRUE(started["job"].is_number_integer()) << started.dump();
    EXPECT_EQ(daemon.Signal(SIGKILL), 128 + SIGKILL);
    EXPECT_TRUE(given.insert(started["job"].get<int>()).second)
        << "job " << started["job"] << " given twice";
  }
  EXPECT_EQ(given.size(), 3u);
}

// A request naming a member twice, or with bytes after a NUL, is refused
// and moves nothing.
TEST_F(DaemonTest, AMemberGivenTwiceOrBytesAfterANulAreRefused) {
  TestDaemon daemon(dir_, Config());
  RpcClient client(daemon.socket());
  ASSERT_TRUE(client.SendRaw(
      R"({"jsonrpc":"2.0","id":1,"method":"move","params":{"pan_deg":1,"pan_deg":2}})"
      "\n"));
  json r = json::parse(client.ReadLine().value_or("{}"));
  EXPECT_EQ(r["error"]["code"], protocol::kInvalidParams) << r.dump();
  EXPECT_NE(r["error"]["message"].get<std::string>().find("$.params.pan_deg appears twice"),
            std::string::npos)
      << r.dump();
  using namespace std::string_literals;
  ASSERT_TRUE(client.SendRaw(
      "{\"jsonrpc\":\"2.0\",\"id\":2,\"method\":\"move\",\"params\":{\"pan_deg\":3}}\0garbage\n"s));
  r = json::parse(client.ReadLine().value_or("{}"));
  EXPECT_EQ(r["error"]["code"], protocol::kParseError) << r.dump();
  const json status = Result(client, "status");
  EXPECT_EQ(status["pan_steps"], 0) << status.dump();
}

// A plan asked for while a job holds the head is made at once, beside it
// (it waited 24 s behind a 12-view verify); `point` refuses a pixel outside
// the image and says what depth it takes; limits narrower than the
// approach say so, with a progress that never goes below 0.
TEST_F(DaemonTest, PlansDuringAJobAndRefusesTargetsAndLimitsItCannotUse) {
  json config = Config();
  {
    TestDaemon daemon(dir_, config);
    RpcClient client(daemon.socket());
    Result(client, "subscribe", {{"topics", {"job"}}});
    ASSERT_EQ(RunJob(client)["state"], "done");
    // A verify that waits a minute at its first view: the plan must come
    // while it still runs, however slow planning is (a sanitizer build).
    const json verify = Result(client, "verify", {{"views", 3}, {"settle_ms", 60000}});
    RpcClient planner(daemon.socket());
    const json plan = Result(planner, "calibration.plan", {{"views", 4}});
    EXPECT_TRUE(plan.contains("motions")) << plan.dump().substr(0, 400);
    const json job = Result(planner, "job.get", {{"job", verify["job"]}});
    EXPECT_TRUE(job["state"] == "running" || job["state"] == "queued") << job.dump();
    Result(planner, "job.cancel", {{"job", verify["job"]}});
    auto ended = [&](const json& e) {
      return e["job"] == verify["job"] && e["state"] != "running" && e["state"] != "queued";
    };
    const json end = client.WaitEvent("job", ended).value_or(json());
    EXPECT_EQ(end["state"], "cancelled") << end.dump();

    json r = client.Call("point", {{"pixel", {1e6, 480}}});
    EXPECT_EQ(r["error"]["code"], protocol::kInvalidParams) << r.dump();
    EXPECT_NE(r["error"]["message"].get<std::string>().find(
                  "is outside the 1280x960 image: u must be 0 to 1280, v 0 to 960"),
              std::string::npos)
        << r.dump();
    r = client.Call("point", {{"pixel", {700, 500}}, {"depth_m", 1e9}});
    EXPECT_NE(r["error"]["message"].get<std::string>().find("at most 1000000 m"), std::string::npos)
        << r.dump();
    EXPECT_EQ(Result(client, "status")["pan_steps"], 0);
    EXPECT_EQ(daemon.Terminate(), 0);
  }
  config["limits"] = {{"pan_deg", {0, 0.3}}};
  TestDaemon daemon(dir_, config);
  RpcClient client(daemon.socket());
  Result(client, "subscribe", {{"topics", {"job"}}});
  const json end = RunJob(client, json::object(), "verify");
  EXPECT_EQ(end["state"], "failed") << end.dump();
  EXPECT_NE(end["error"]["message"].get<std::string>().find(
                "are narrower than the 0.5 degrees every view is approached from below by"),
            std::string::npos)
      << end.dump();
  for (const json& e : client.seen()) {
    if (e.value("topic", "") == "job") {
      EXPECT_GE(e["progress"].get<double>(), 0) << e.dump();
    }
  }
}

// A hand-edited calibration.json with values no calibration has is set
// aside at start-up, as a corrupt one is, naming the member.
TEST_F(DaemonTest, AnImpossibleCalibrationIsSetAsideNamingTheMember) {
  json good;
  {
    TestDaemon daemon(dir_, Config());
    RpcClient client(daemon.socket());
    Result(client, "subscribe", {{"topics", {"job"}}});
    ASSERT_EQ(RunJob(client)["state"], "done");
    good = Result(client, "calibration.get");
    EXPECT_EQ(daemon.Terminate(), 0);
  }
  const fs::path file = dir_ / "state" / "calibration.json";
  const std::pair<json, std::string> edits[] = {
      {{{"intrinsics", {{"ku", 1e308}}}}, "$.intrinsics.ku: expected a number from 1 to 1000000"},
      {{{"rms_px", -1}}, "$.rms_px: expected a number from 0"},
      {{{"created", nullptr}}, "$.created: missing"},
      {{{"session", "../../../../etc"}}, "$.session: \"../../../../etc\" climbs out"},
      {{{"padding", std::string(20 << 20, ' ')}}, "more than the 1048576 allowed"}};
  for (const auto& [edit, said] : edits) {
    json bad = good;
    bad.merge_patch(edit);
    for (const auto& e : fs::directory_iterator(dir_ / "state")) {
      if (e.path().filename().string().rfind("calibration.json.corrupt-", 0) == 0) fs::remove(e);
    }
    std::ofstream(file) << bad.dump();
    TestDaemon daemon(dir_, Config());
    RpcClient client(daemon.socket());
    const json c = Result(client, "status")["calibration"];
    EXPECT_EQ(c["present"], false) << edit.dump().substr(0, 200);
    EXPECT_NE(c.value("set_aside", "").find(said), std::string::npos) << c.dump().substr(0, 400);
    EXPECT_FALSE(fs::exists(file));
    EXPECT_EQ(ErrorCode(client, "point", {{"pixel", {700, 500}}}), protocol::kNotFound);
  }
}

}  // namespace
}  // namespace pthead::test
