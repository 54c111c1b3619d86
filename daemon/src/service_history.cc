// The calibrations kept in their sessions: calibration.list,
// calibration.use, calibration.compare and calibration.history
// (docs/protocol.md). Reading and
// comparing them is done on the planning thread, never on the IO thread.
#include <spdlog/spdlog.h>

#include <filesystem>

#include "params.h"
#include "pthead/calib/compare.h"
#include "pthead/calib/files.h"
#include "pthead/daemon/service.h"

namespace pthead::daemon {

using nlohmann::json;

void Service::CalibrationList(const json& params, const std::shared_ptr<Client>&, Done done) {
  if (Status s = OnlyKnown(params, {}); !s) return done(s.error());
  On(
      planning_, [this]() -> Result<json> { return KeptList(); }, std::move(done));
}

json Service::KeptList() const {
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
        {"target", c.value("target", "chart")},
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
  return json{{"calibrations", list}};
}

Result<calib::CalibrationFile> Service::Named(const json& params, const char* key,
                                              const std::string& purpose) const {
  const json& name = params.contains(key) ? params[key] : json("current");
  if (!name.is_string()) {
    return BadParams(std::string(key) +
                     ": give a kept calibration's session, as calibration.list names it "
                     "(sessions/NAME), or \"current\"");
  }
  if (name == "current") return CurrentCalibration(purpose);
  return store_.KeptCalibration(name.get<std::string>());
}

void Service::CalibrationCompare(const json& params, const std::shared_ptr<Client>&, Done done) {
  if (Status s = OnlyKnown(params, {"a", "b", "range_m", "max_factor"}); !s) return done(s.error());
  if (!params.contains("a")) {
    return done(BadParams(
        "a: give the session of a kept calibration to compare, as calibration.list names it "
        "(sessions/NAME); b is the current calibration unless given"));
  }
  calib::CompareOptions options = calib::CompareOptionsOf(QualityOptions());
  if (Status s = NumberIn(params, "range_m", 1e-3, 1e6, "metres", &options.range_m); !s) {
    return done(s.error());
  }
  if (Status s = NumberIn(params, "max_factor", 1, 100, "", &options.max_factor); !s) {
    return done(s.error());
  }
  On(
      planning_,
      [this, params, options]() -> Result<json> {
        auto a = Named(params, "a");
        if (!a) return a.error().With("a");
        auto b = Named(params, "b");
        if (!b) return b.error().With("b");
        auto comparison = calib::CompareCalibrations(*a, *b, options);
        if (!comparison) return comparison.error();
        json out = calib::ToJson(*comparison);
        out["a"] = {{"session", a->session}, {"created", a->created}};
        out["b"] = {{"session", b->session}, {"created", b->created}};
        return out;
      },
      std::move(done));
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

void Service::CalibrationHistory(const json& params, const std::shared_ptr<Client>&, Done done) {
  if (Status s = OnlyKnown(params, {"calibration"}); !s) return done(s.error());
  On(
      planning_,
      [this, params]() -> Result<json> {
        auto c = Named(params, "calibration", "with a history");
        if (!c) return c.error();
        json checks = json::array();
        for (const json& v : store_.VerificationsOf(c->created)) {
          json check = {{"session", v.value("session", "")},
                        {"target", v.value("target", "chart")},
                        {"verdict", v.value("verdict", "")},
                        {"factor", v.value("factor", json())}};
          for (const char* key : {"change_factor", "change"}) {
            if (v.contains(key)) check[key] = v[key];
          }
          checks.push_back(check);
        }
        return json{{"calibration", c->created},
                    {"session", c->session.empty() ? json(nullptr) : json(c->session)},
                    {"checks", checks}};
      },
      std::move(done));
}

}  // namespace pthead::daemon
