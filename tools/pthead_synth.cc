// pthead-synth: renders a capture session of the simulated head, from the
// ground truth of a daemon config, for trying the solver without hardware.
#include <CLI/CLI.hpp>
#include <filesystem>
#include <iostream>
#include <optional>

#include "cli_checks.h"
#include "pthead/calib/files.h"
#include "pthead/calib/json_io.h"
#include "pthead/image/codec.h"
#include "pthead/sim/config.h"
#include "pthead/sim/scenarios.h"
#include "pthead/sim/surroundings.h"
#include "pthead/version.h"

namespace fs = std::filesystem;
using namespace pthead;

namespace {

struct SynthArgs {
  std::string config, out;
  double motion_deg = 5.0, pan0 = 0, tilt0 = 0;
  std::optional<double> step_deg, tilt_step_deg;
  // A scene's session (the config's sim.scene): its grid and span.
  std::vector<int> grid = {5, 5};
  std::vector<double> span = {20, 20};
};

int Fail(const std::string& message) {
  std::cerr << "pthead-synth: " << message << "\n";
  return 1;
}

// The paper's sequence from (pan0, tilt0): tilt by motion_deg, then pan by
// it, each rounded to whole steps: the steps of the three views, and their
// angles in the session.
std::vector<calib::SessionView> SequenceViews(const SynthArgs& args, const calib::Session& session,
                                              std::vector<calib::PanTilt>* angles) {
  const long p0 = std::lround(args.pan0 / session.pan_step_deg),
             t0 = std::lround(args.tilt0 / session.tilt_step_deg),
             mp = std::lround(args.motion_deg / session.pan_step_deg),
             mt = std::lround(args.motion_deg / session.tilt_step_deg);
  const long steps[3][2] = {{p0, t0}, {p0, t0 + mt}, {p0 + mp, t0 + mt}};
  std::vector<calib::SessionView> views;
  for (const auto& st : steps) {
    calib::SessionView v;
    v.pan_steps = st[0];
    v.tilt_steps = st[1];
    views.push_back(v);
    angles->push_back({calib::DegToRad(static_cast<double>(st[0]) * session.pan_step_deg),
                       calib::DegToRad(static_cast<double>(st[1]) * session.tilt_step_deg)});
  }
  return views;
}

// View k of the truth: a chessboard's image rendered into `out`, or a
// points chart's points projected with 0.5 px of noise.
Status FillView(const sim::SimConfig& sim, const sim::Scenario& truth, size_t k,
                const fs::path& out, calib::SessionView* v) {
  const calib::Rigid camera_from_world = truth.scene.CameraFromWorld(truth.poses[k]);
  if (sim.scene.chart.type != calib::Chart::Type::kChessboard) {
    const auto p = sim::ProjectViews(truth.scene, {truth.poses[k]}, 0.5, k + 1);
    v->world = p.views[0].world;
    v->points = p.views[0].image;
    return {};
  }
  v->image = "view-" + std::to_string(k) + ".png";
  sim::RenderOptions render = sim.render;
  render.seed = k + 1;
  auto img = sim::Render(truth.scene, camera_from_world, render);
  if (!img) return img.error();
  auto png = image::EncodePng(*img, 6);
  if (!png) return png.error();
  return pthead::WriteFileAtomically(out / v->image, *png);
}

// A scene's grid from (pan0, tilt0), row by row, each row the other way
// from the one before (as the daemon's calibrate {"target": "scene"}), on
// whole steps.
std::vector<calib::SessionView> GridViews(const SynthArgs& args, const calib::Session& session,
                                          std::vector<calib::PanTilt>* angles) {
  std::vector<calib::SessionView> views;
  const int cols = args.grid[0], rows = args.grid[1];
  for (int r = 0; r < rows; ++r) {
    for (int i = 0; i < cols; ++i) {
      const int c = r % 2 == 0 ? i : cols - 1 - i;
      const double pan = args.pan0 + args.span[0] * (2.0 * c / (cols - 1) - 1);
      const double tilt = args.tilt0 + args.span[1] * (2.0 * r / (rows - 1) - 1);
      calib::SessionView v;
      v.pan_steps = std::lround(pan / session.pan_step_deg);
      v.tilt_steps = std::lround(tilt / session.tilt_step_deg);
      v.image = "view-" + std::to_string(views.size()) + ".png";
      angles->push_back(
          {calib::DegToRad(static_cast<double>(v.pan_steps) * session.pan_step_deg),
           calib::DegToRad(static_cast<double>(v.tilt_steps) * session.tilt_step_deg)});
      views.push_back(v);
    }
  }
  return views;
}

// View k of a scene's truth: the surroundings rendered from the camera's
// true pose, each view two seconds after the one before (what moves, moves).
Status FillSceneView(const sim::SimConfig& sim, const sim::Scenario& truth, size_t k,
                     const fs::path& out, const calib::SessionView& v) {
  const calib::Rigid camera_from_base =
      truth.scene.CameraFromWorld(truth.poses[k]) * truth.scene.base_from_world.Inverse();
  sim::RenderOptions render = sim.render;
  render.seed = k + 1;
  cv::Mat reflectance;
  if (Status st = sim::RenderSurroundings(*sim.camera.surroundings, truth.scene.intrinsics,
                                          truth.scene.image_size, camera_from_base,
                                          2.0 * static_cast<double>(k), render, &reflectance);
      !st) {
    return st;
  }
  auto img = sim::Expose(reflectance, render);
  if (!img) return img.error();
  auto png = image::EncodePng(*img, 6);
  if (!png) return png.error();
  return pthead::WriteFileAtomically(out / v.image, *png);
}

// A scene session's start, from the config's calibration.scene (as the
// daemon takes it without a calibration).
Result<calib::Session::SceneStart> SceneStartOf(const nlohmann::json& config,
                                                const calib::Session& session,
                                                const std::string& where) {
  const nlohmann::json scene = config.contains("calibration")
                                   ? config["calibration"].value("scene", nlohmann::json())
                                   : nlohmann::json();
  if (!scene.is_object() || !scene.contains("focal_px") || !scene.contains("offset_m")) {
    return MakeError(ErrorCode::kInvalidArgument,
                     where +
                         ": a scene's session starts its solve from calibration.scene.focal_px "
                         "and offset_m; give them (the lens' and the mount's drawings)");
  }
  auto focal = pthead::json_io::NumberIn(scene["focal_px"],
                                         where + ": $.calibration.scene.focal_px", 1, 1e6);
  if (!focal) return focal.error();
  auto centre =
      calib::json_io::Vector3(scene["offset_m"], where + ": $.calibration.scene.offset_m");
  if (!centre) return centre.error();
  calib::Session::SceneStart start;
  start.intrinsics = {
      *focal, *focal, session.image_size.width / 2.0, session.image_size.height / 2.0, 0, {}};
  start.camera_from_robot = {Eigen::Matrix3d::Identity(), -*centre};
  start.offset_m = centre->norm();
  start.offset_from = "the config (calibration.scene.offset_m)";
  start.encoder_sigma_deg = session.pan_step_deg;
  return start;
}

// truth.json: what the session's solve should recover.
// A scene's has no world: camera_from_world null.
Status WriteTruth(const sim::Scenario& truth, bool scene, const fs::path& out) {
  const calib::Calibration t = sim::TruthOf(truth);
  const nlohmann::json doc = {
      {"intrinsics", calib::json_io::ToJson(t.intrinsics)},
      {"camera_from_robot", calib::json_io::ToJson(t.camera_from_robot)},
      {"camera_from_world",
       scene ? nlohmann::json(nullptr) : calib::json_io::ToJson(t.camera_from_world)},
      {"kinematics", calib::json_io::ToJson(t.kinematics)}};
  return pthead::WriteFileAtomically(out / "truth.json", doc.dump(2) + "\n");
}

int Synthesize(const SynthArgs& args) {
  auto doc = calib::json_io::ReadFile(args.config);
  if (!doc) return Fail(doc.error().message);
  auto sim = sim::SimConfigFromJson(*doc, args.config);
  if (!sim) return Fail(sim.error().message);
  std::error_code ec;
  fs::create_directories(args.out, ec);
  if (ec) return Fail("cannot create " + args.out + ": " + ec.message());

  calib::Session session;
  session.chart = sim->scene.chart;
  session.image_size = sim->scene.image_size;
  session.pan_step_deg = args.step_deg.value_or(sim->pan_tilt.step.pan_deg);
  session.tilt_step_deg =
      args.tilt_step_deg.value_or(args.step_deg.value_or(sim->pan_tilt.step.tilt_deg));
  const bool scene = sim->camera.surroundings.has_value();
  std::vector<calib::PanTilt> angles;
  if (scene) {
    session.target = calib::Session::Target::kScene;
    auto start = SceneStartOf(*doc, session, args.config);
    if (!start) return Fail(start.error().message);
    session.scene_start = *start;
    session.views = GridViews(args, session, &angles);
  } else {
    session.views = SequenceViews(args, session, &angles);
  }
  // The head as sim.pan_tilt builds it (its axis_skew_deg and
  // tilt_axis_offset_m), in the frames of the axes kinematics.
  const sim::Scenario truth = sim::PanTiltScenario("synth", sim->scene, sim->pan_tilt, angles);
  for (size_t k = 0; k < session.views.size(); ++k) {
    Status st = scene ? FillSceneView(*sim, truth, k, args.out, session.views[k])
                      : FillView(*sim, truth, k, args.out, &session.views[k]);
    if (!st) return Fail(st.error().message);
  }
  if (auto st = calib::WriteSession(session, fs::path(args.out) / "session.json"); !st) {
    return Fail(st.error().message);
  }
  if (Status st = WriteTruth(truth, scene, args.out); !st) return Fail(st.error().message);
  std::cout << "wrote " << args.out << "/session.json (" << session.views.size()
            << (scene ? " views of the scene" : " views") << ") and truth.json\n";
  return 0;
}

int Run(int argc, char** argv) {
  CLI::App app{
      "pthead-synth: renders the paper's three-view sequence (tilt, then pan) of the "
      "simulated head into a capture session folder; with the config's sim.scene, a grid of "
      "views of the scene around the head instead (no chart)",
      "pthead-synth"};
  app.set_version_flag("--version", std::string("pthead-synth ") + kVersion);
  SynthArgs args;
  app.add_option("-c,--config", args.config, "Daemon config with the sim ground truth")->required();
  app.add_option("-o,--out", args.out, "Session folder to create")->required();
  app.add_option("--motion-deg", args.motion_deg, "Size of each motion")
      ->capture_default_str()
      ->check(tools::kFinite & CLI::Range(-90.0, 90.0));
  app.add_option("--pan0", args.pan0, "Start pan (degrees)")
      ->capture_default_str()
      ->check(tools::kFinite & CLI::Range(-180.0, 180.0));
  app.add_option("--tilt0", args.tilt0, "Start tilt (degrees)")
      ->capture_default_str()
      ->check(tools::kFinite & CLI::Range(-90.0, 90.0));
  app.add_option("--step-deg", args.step_deg,
                 "Degrees a step on both axes (default: the config's sim.pan_tilt)")
      ->check(tools::kPositive);
  app.add_option("--tilt-step-deg", args.tilt_step_deg, "Degrees a step on the tilt axis")
      ->check(tools::kPositive);
  app.add_option("--grid", args.grid,
                 "A scene's session (the config's sim.scene): views along pan and tilt")
      ->expected(2)
      ->delimiter(',')
      ->check(CLI::Range(2, 9))
      ->capture_default_str();
  app.add_option("--span", args.span,
                 "A scene's session: degrees each way from (pan0, tilt0), pan,tilt")
      ->expected(2)
      ->delimiter(',')
      ->check(CLI::Range(1.0, 90.0))
      ->capture_default_str();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  return Synthesize(args);
}

}  // namespace

int main(int argc, char** argv) {
  return pthead::tools::RunGuarded("pthead-synth", Run, argc, argv);
}
