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
#include "pthead/version.h"

namespace fs = std::filesystem;
using namespace pthead;

namespace {

int Run(int argc, char** argv) {
  CLI::App app{
      "pthead-synth: renders the paper's three-view sequence (tilt, then pan) of the "
      "simulated head into a capture session folder",
      "pthead-synth"};
  app.set_version_flag("--version", std::string("pthead-synth ") + kVersion);
  std::string config, out;
  double motion_deg = 5.0, pan0 = 0, tilt0 = 0;
  std::optional<double> step_deg, tilt_step_deg;
  app.add_option("-c,--config", config, "Daemon config with the sim ground truth")->required();
  app.add_option("-o,--out", out, "Session folder to create")->required();
  app.add_option("--motion-deg", motion_deg, "Size of each motion")
      ->capture_default_str()
      ->check(tools::kFinite & CLI::Range(-90.0, 90.0));
  app.add_option("--pan0", pan0, "Start pan (degrees)")
      ->capture_default_str()
      ->check(tools::kFinite & CLI::Range(-180.0, 180.0));
  app.add_option("--tilt0", tilt0, "Start tilt (degrees)")
      ->capture_default_str()
      ->check(tools::kFinite & CLI::Range(-90.0, 90.0));
  app.add_option("--step-deg", step_deg,
                 "Degrees a step on both axes (default: the config's sim.pan_tilt)")
      ->check(tools::kPositive);
  app.add_option("--tilt-step-deg", tilt_step_deg, "Degrees a step on the tilt axis")
      ->check(tools::kPositive);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  auto fail = [](const std::string& m) {
    std::cerr << "pthead-synth: " << m << "\n";
    return 1;
  };
  auto doc = calib::json_io::ReadFile(config);
  if (!doc) return fail(doc.error().message);
  auto sim = sim::SimConfigFromJson(*doc, config);
  if (!sim) return fail(sim.error().message);
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec) return fail("cannot create " + out + ": " + ec.message());

  calib::Session session;
  session.chart = sim->scene.chart;
  session.image_size = sim->scene.image_size;
  session.pan_step_deg = step_deg.value_or(sim->pan_tilt.step.pan_deg);
  session.tilt_step_deg = tilt_step_deg.value_or(step_deg.value_or(sim->pan_tilt.step.tilt_deg));
  const long p0 = std::lround(pan0 / session.pan_step_deg),
             t0 = std::lround(tilt0 / session.tilt_step_deg),
             mp = std::lround(motion_deg / session.pan_step_deg),
             mt = std::lround(motion_deg / session.tilt_step_deg);
  const long steps[3][2] = {{p0, t0}, {p0, t0 + mt}, {p0 + mp, t0 + mt}};
  std::vector<calib::PanTilt> angles;
  for (const auto& st : steps) {
    angles.push_back({calib::DegToRad(static_cast<double>(st[0]) * session.pan_step_deg),
                      calib::DegToRad(static_cast<double>(st[1]) * session.tilt_step_deg)});
  }
  // The head as sim.pan_tilt builds it (its axis_skew_deg and
  // tilt_axis_offset_m), in the frames of the axes kinematics.
  const sim::Scenario truth = sim::PanTiltScenario("synth", sim->scene, sim->pan_tilt, angles);
  for (size_t k = 0; k < 3; ++k) {
    calib::SessionView v;
    v.pan_steps = steps[k][0];
    v.tilt_steps = steps[k][1];
    const calib::Rigid camera_from_world = truth.scene.CameraFromWorld(truth.poses[k]);
    if (session.chart.type == calib::Chart::Type::kChessboard) {
      v.image = "view-" + std::to_string(k) + ".png";
      sim->render.seed = k + 1;
      auto img = sim::Render(truth.scene, camera_from_world, sim->render);
      if (!img) return fail(img.error().message);
      auto png = image::EncodePng(*img, 6);
      if (!png) return fail(png.error().message);
      if (auto st = pthead::WriteFileAtomically(fs::path(out) / v.image, *png); !st) {
        return fail(st.error().message);
      }
    } else {
      const auto p = sim::ProjectViews(truth.scene, {truth.poses[k]}, 0.5, k + 1);
      v.world = p.views[0].world;
      v.points = p.views[0].image;
    }
    session.views.push_back(v);
  }
  if (auto st = calib::WriteSession(session, fs::path(out) / "session.json"); !st) {
    return fail(st.error().message);
  }
  const calib::Calibration t = sim::TruthOf(truth);
  const nlohmann::json truth_doc = {
      {"intrinsics", calib::json_io::ToJson(t.intrinsics)},
      {"camera_from_robot", calib::json_io::ToJson(t.camera_from_robot)},
      {"camera_from_world", calib::json_io::ToJson(t.camera_from_world)},
      {"kinematics", calib::json_io::ToJson(t.kinematics)}};
  if (auto st = pthead::WriteFileAtomically(fs::path(out) / "truth.json", truth_doc.dump(2) + "\n");
      !st) {
    return fail(st.error().message);
  }
  std::cout << "wrote " << out << "/session.json (3 views) and truth.json\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return pthead::tools::RunGuarded("pthead-synth", Run, argc, argv);
}
