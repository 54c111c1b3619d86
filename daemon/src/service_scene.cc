// calibrate {"target": "scene"} (docs/protocol.md): a calibration on the
// scene the head sees, without a chart; and the chart calibration the
// methods that need a world frame (verify, planning, point at a world
// point) take.
#include <spdlog/spdlog.h>

#include "params.h"
#include "pthead/calib/scene.h"
#include "pthead/daemon/service.h"
#include "pthead/json_io.h"

namespace pthead::daemon {

namespace fs = std::filesystem;
using nlohmann::json;

Result<calib::CalibrationFile> Service::CurrentChartCalibration(const std::string& purpose) const {
  auto current = CurrentCalibration(purpose);
  if (!current) return current;
  if (current->target == calib::CalibrationFile::Target::kScene) {
    return MakeError(ErrorCode::kNotFound,
                     "there is no chart calibration " + purpose +
                         ": the current one is a scene's, which has no world frame; run one "
                         "with `ptheadctl calibrate`");
  }
  return current;
}

namespace {

// [a, b] at params[key] into *a, *b when present: `what` says what they
// must be, each within [lo, hi].
Status PairIn(const json& params, const char* key, double lo, double hi, bool integers,
              const std::string& what, double* a, double* b) {
  if (!params.contains(key)) return {};
  const json& v = params[key];
  auto fits = [&](const json& x) {
    if (!x.is_number()) return false;
    const double d = x.get<double>();
    return d >= lo && d <= hi && (!integers || d == std::floor(d));
  };
  if (!v.is_array() || v.size() != 2 || !fits(v[0]) || !fits(v[1])) {
    return BadParams(std::string(key) + " must be " + what + ", got " + v.dump());
  }
  *a = v[0].get<double>();
  *b = v[1].get<double>();
  return {};
}

// The grid and span_deg of a scene's calibration or check, when given.
Status GridIn(const json& params, SceneGrid* grid) {
  double cols = grid->cols, rows = grid->rows;
  if (Status s =
          PairIn(params, "grid", 2, 9, true,
                 "[pan, tilt], the views along each axis, whole numbers from 2 to 9", &cols, &rows);
      !s) {
    return s;
  }
  grid->cols = static_cast<int>(cols);
  grid->rows = static_cast<int>(rows);
  return PairIn(params, "span_deg", 1, 90, false,
                "[pan, tilt], degrees each way from where the head is, 1 to 90",
                &grid->span_pan_deg, &grid->span_tilt_deg);
}

}  // namespace

Result<SceneSpec> Service::SceneCalibrateSpec(const json& params) const {
  if (Status s = OnlyKnown(params, {"target", "grid", "span_deg", "frames_per_view", "model",
                                    "kinematics", "settle_ms"});
      !s) {
    return s.error();
  }
  SceneSpec spec(config_.sequence);
  if (Status s = GridIn(params, &spec.grid); !s) return s.error();
  if (Status s = IntegerIn(params, "settle_ms", 0, 60000, &spec.settle_ms); !s) return s.error();
  if (Status s =
          IntegerIn(params, "frames_per_view", 1, calib::kMaxFramesPerView, &spec.frames_per_view);
      !s) {
    return s.error();
  }
  if (params.contains("model") && params["model"] != "pinhole") {
    return BadParams(
        "model must be \"pinhole\" for a scene calibration: its solver holds the lens' "
        "distortion at the start's, got " +
        params["model"].dump());
  }
  spec.approach_deg = config_.sequence.approach_deg;
  spec.quality = QualityOptions();
  // The start: the current calibration's, else the config's drawings.
  calib::SceneSolveOptions& solve = spec.scene.solve;
  std::string kinematics(calib::ToString(config_.calibration.kinematics));
  if (params.contains("kinematics")) {
    if (!params["kinematics"].is_string()) return BadParams("kinematics must be a string");
    kinematics = params["kinematics"].get<std::string>();
  }
  auto km = calib::ParseKinematicsModel(kinematics);
  if (!km) {
    return BadParams("kinematics must be " + calib::KinematicsModelNames() + ", got \"" +
                     kinematics + "\"");
  }
  solve.kinematics.model = *km;
  const drivers::StepSize step = head_->Resolution();
  solve.encoder_sigma_rad =
      calib::DegToRad(config_.pan_tilt.encoder_sigma_steps * std::max(step.pan_deg, step.tilt_deg));
  auto current = CurrentCalibration("");
  if (current) {
    solve.start = current->solution.calibration.intrinsics;
    solve.camera_from_robot = current->solution.calibration.camera_from_robot;
    if (*km == calib::KinematicsModel::kAxes) {
      // The current axes where it has them, else ideal ones to start from.
      const calib::Kinematics& k = current->solution.calibration.kinematics;
      solve.kinematics.axis_skew_rad = k.axis_skew_rad;
      solve.kinematics.axis_offset_m = k.axis_offset_m;
    }
    const bool scene = current->target == calib::CalibrationFile::Target::kScene;
    solve.offset_m = scene ? current->scene.value("offset_m", solve.camera_from_robot.t.norm())
                           : solve.camera_from_robot.t.norm();
    spec.offset_from = scene ? current->scene.value("offset_from", "")
                             : "the chart calibration of " + current->created;
    return spec;
  }
  const CalibrationConfig& c = config_.calibration;
  if (!c.scene_focal_px || !c.scene_offset_m) {
    return MakeError(ErrorCode::kNotFound,
                     "a scene calibration starts from the current calibration, and there is "
                     "none: calibrate on the chart once, or give calibration.scene.focal_px and "
                     "offset_m in the config (from the lens' and the mount's drawings)");
  }
  // The principal point at the image's centre, once a frame says where.
  solve.start = calib::Intrinsics{*c.scene_focal_px, *c.scene_focal_px, 0, 0, 0, {}};
  spec.principal_at_centre = true;
  // The camera's centre c in the robot frame: camera_from_robot = [I | -c].
  solve.camera_from_robot = {Eigen::Matrix3d::Identity(), -*c.scene_offset_m};
  solve.offset_m = c.scene_offset_m->norm();
  spec.offset_from = "the config (calibration.scene.offset_m)";
  return spec;
}

void Service::CalibrateScene(const json& params, Done done) {
  auto read = SceneCalibrateSpec(params);
  if (!read) return done(read.error());
  const SceneSpec& spec = *read;
  const SceneGrid& grid = spec.grid;
  const int views = grid.cols * grid.rows;
  StartJob(
      "calibrate", VerifyStages(views) + 1,
      "calibration on the scene, " + std::to_string(grid.cols) + " x " + std::to_string(grid.rows) +
          " views over +-" + json_io::NumberText(grid.span_pan_deg) + " deg of pan and +-" +
          json_io::NumberText(grid.span_tilt_deg) + " deg of tilt",
      [this, spec](const Lease& lease, const Job& job,
                   const Sequencer::OnProgress& progress) -> Result<json> {
        Sequencer sequencer(*head_, store_, config_.chart);
        auto result = sequencer.RunScene(lease, spec, progress, job.cancel, job.stay);
        if (!result) return result.error();
        return Adopt(*result, job);
      },
      std::move(done));
}

fs::path Service::SceneReference(const std::string& created) const {
  const std::vector<json> verifies = store_.VerificationsOf(created);
  for (auto v = verifies.rbegin(); v != verifies.rend(); ++v) {
    if (v->value("target", "") == "scene" && v->value("verdict", "") == "reference") {
      return store_.dir() / v->value("session", "");
    }
  }
  return {};
}

void Service::VerifyScene(const json& params, Done done) {
  if (Status s =
          OnlyKnown(params, {"target", "reference", "grid", "span_deg", "tolerance", "settle_ms"});
      !s) {
    return done(s.error());
  }
  SceneVerifySpec spec(config_.sequence);
  auto record = OptBool(params, "reference", false);
  if (!record) return done(record.error());
  if (Status s = GridIn(params, &spec.grid); !s) return done(s.error());
  if (Status s = IntegerIn(params, "settle_ms", 0, 60000, &spec.settle_ms); !s) {
    return done(s.error());
  }
  if (Status s = NumberIn(params, "tolerance", 1, 100, "", &spec.check.tolerance); !s) {
    return done(s.error());
  }
  spec.approach_deg = config_.sequence.ApproachDegFor(true);
  const drivers::StepSize step = head_->Resolution();
  spec.check.repeat_sigma_rad =
      calib::DegToRad(config_.pan_tilt.repeat_sigma_steps * std::max(step.pan_deg, step.tilt_deg));
  auto calibration = CurrentCalibration("to check");
  if (!calibration) return done(calibration.error());
  spec.frames_per_view = calibration->frames_per_view;
  StartJob(
      "verify", VerifyStages(spec.grid.cols * spec.grid.rows), "check on the scene",
      [this, spec, record = *record, calibration = std::move(*calibration)](
          const Lease& lease, const Job& job,
          const Sequencer::OnProgress& progress) mutable -> Result<json> {
        if (!record) spec.reference = SceneReference(calibration.created);
        Sequencer sequencer(*head_, store_, config_.chart);
        auto result =
            sequencer.VerifyScene(lease, spec, calibration, progress, job.cancel, job.stay);
        if (!result) return result.error();
        json j = {{"verdict", "reference"}};
        if (result->check) {
          const calib::SceneCheck& c = *result->check;
          spdlog::info("job {}: the scene {} in {:.2f} s: factor {:.2f}, change factor {:.2f}",
                       job.id, c.ok ? "is as the calibration predicts" : "changed", result->seconds,
                       c.factor, c.change_factor);
          j = calib::ToJson(c);
          j["reference"] = fs::relative(spec.reference, store_.dir()).string();
        } else {
          spdlog::info("job {}: recorded the scene's reference of the calibration of {}", job.id,
                       calibration.created);
        }
        j["target"] = "scene";
        j["calibration"] = calibration.created;
        j["features"] = result->features;
        j["warnings"] = result->warnings;
        for (const std::string& w : result->warnings) spdlog::warn("job {}: {}", job.id, w);
        j["session_path"] = result->session.string();
        j["report_path"] = nullptr;  // a reference has none
        if (result->check && result->report.index.empty()) {
          spdlog::warn("job {}: {}", job.id, result->report.error);
        } else if (result->check) {
          j["report_path"] = result->report.index.string();
        }
        j["seconds"] = result->seconds;
        return j;
      },
      std::move(done));
}

}  // namespace pthead::daemon
