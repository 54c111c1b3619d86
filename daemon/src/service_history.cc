// The calibrations kept in their sessions: calibration.list and
// calibration.use (docs/protocol.md).
#include <spdlog/spdlog.h>

#include <filesystem>

#include "params.h"
#include "pthead/calib/files.h"
#include "pthead/daemon/service.h"

namespace pthead::daemon {

using nlohmann::json;

void Service::CalibrationList(const json& params, const std::shared_ptr<Client>&, Done done) {
  if (Status s = OnlyKnown(params, {}); !s) return done(s.error());
  json current;
  {
    std::lock_guard lock(calibration_mu_);
    current = calibration_;
  }
  json list = json::array();
  for (const Store::Kept& k : store_.KeptCalibrations()) {
    const json& c = k.calibration;
    json entry = {
        {"session", k.session},
        {"created", c.value("created", "")},
        {"target", "chart"},
        {"method", c.value("method", "")},
        {"model", c.value("model", "")},
        {"kinematics", c.value("kinematics", json::object()).value("model", "ideal")},
        {"rms_px", c.value("rms_px", json())},
        {"verdict", c.value("quality", json::object()).value("verdict", json())},
        {"views", c.value("per_view_rms_px", json::array()).size()},
        {"current", current.is_object() && current.value("created", "") == c.value("created", "") &&
                        current.value("session", "") == k.session},
        {"verify", nullptr}};
    if (k.verification.is_object()) {
      const json& v = k.verification;
      entry["verify"] = {{"session", v.value("session", "")},
                         {"verdict", v.value("verdict", "")},
                         {"factor", v.value("factor", json())}};
    }
    list.push_back(entry);
  }
  done(json{{"calibrations", list}});
}

void Service::CalibrationUse(const json& params, const std::shared_ptr<Client>&, Done done) {
  if (Status s = OnlyKnown(params, {"session"}); !s) return done(s.error());
  if (!params.contains("session") || !params["session"].is_string()) {
    return done(
        BadParams("session: give the session of a kept calibration, as calibration.list "
                  "names it (sessions/NAME)"));
  }
  {
    std::lock_guard lock(jobs_mu_);
    for (const auto& [id, job] : jobs_) {
      if (job->kind == "calibrate" &&
          (job->state == JobState::kQueued || job->state == JobState::kRunning)) {
        return done(MakeError(ErrorCode::kBusy,
                              "job " + std::to_string(id) +
                                  " is calibrating: its calibration becomes the current one "
                                  "when it ends; use another after it"));
      }
    }
  }
  auto kept = store_.KeptCalibration(params["session"].get<std::string>());
  if (!kept) return done(kept.error());
  // Atomically: the current calibration is this one, or still the one before.
  if (Status s = store_.SaveCalibration(*kept); !s) return done(s.error());
  json doc = json::parse(calib::CalibrationToJson(*kept));
  {
    std::lock_guard lock(calibration_mu_);
    calibration_ = doc;
  }
  spdlog::info("the calibration of {} ({}) is the current one again", kept->session, kept->created);
  const std::filesystem::path index = store_.dir() / kept->session / "report" / "index.html";
  std::error_code ec;
  doc["report_path"] = std::filesystem::exists(index, ec) ? json(index.string()) : json(nullptr);
  done(doc);
}

}  // namespace pthead::daemon
