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

struct SynthArgs {
  std::string config, out;
  double motion_deg = 5.0, pan0 = 0, tilt0 = 0;
  std::optional<double> step_deg, tilt_step_deg;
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

// truth.json: what the session's solve should recover.
Status WriteTruth(const sim::Scenario& truth, const fs::path& out) {
  const calib::Calibration t = sim::TruthOf(truth);
  const nlohmann::json doc = {{"intrinsics", calib::json_io::ToJson(t.intrinsics)},
                              {"camera_from_robot", calib::json_io::ToJson(t.camera_from_robot)},
                              {"camera_from_world", calib::json_io::ToJson(t.camera_from_world)},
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
  std::vector<calib::PanTilt> angles;
  session.views = SequenceViews(args, session, &angles);
  // The head as sim.pan_tilt builds it (its axis_skew_deg and
  // tilt_axis_offset_m), in the frames of the axes kinematics.
  const sim::Scenario truth = sim::PanTiltScenario("synth", sim->scene, sim->pan_tilt, angles);
  for (size_t k = 0; k < session.views.size(); ++k) {
    if (Status st = FillView(*sim, truth, k, args.out, &session.views[k]); !st) {
      return Fail(st.error().message);
    }
  }
  if (auto st = calib::WriteSession(session, fs::path(args.out) / "session.json"); !st) {
    return Fail(st.error().message);
  }
  if (Status st = WriteTruth(truth, args.out); !st) return Fail(st.error().message);
  std::cout << "wrote " << args.out << "/session.json (3 views) and truth.json\n";
  return 0;
}

int Run(int argc, char** argv) {
  CLI::App app{
      "pthead-synth: renders the paper's three-view sequence (tilt, then pan) of the "
      "simulated head into a capture session folder",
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
