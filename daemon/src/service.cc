#include "pthead/daemon/service.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <asio/post.hpp>
#include <asio/steady_timer.hpp>
#include <cmath>
#include <string_view>
#include <utility>

#include "params.h"
#include "pthead/calib/detect.h"
#include "pthead/calib/exports.h"
#include "pthead/calib/files.h"
#include "pthead/calib/pointing.h"
#include "pthead/calib/verify.h"
#include "pthead/daemon/sequencer.h"
#include "pthead/daemon/threads.h"
#include "pthead/version.h"

namespace pthead::daemon {

using drivers::Steps;
using nlohmann::json;

namespace {

constexpr size_t kJobsKept = 32;

// The farthest `point` takes a pixel's depth_m: beyond it the angles no
// longer change by a step.
constexpr double kMaxDepthM = 1e6;

// The `state` of status: what holds the head, else whether a device is at fault.
const char* StateOf(const HeadState& s) {
  if (!s.busy) return s.fault.empty() && s.camera_gone.empty() ? "idle" : "fault";
  switch (s.busy->activity) {
    case Activity::kMove:
      return "moving";
    case Activity::kHome:
      return "homing";
    case Activity::kCapture:
      return "capturing";
    case Activity::kJob:
      return "calibrating";
    case Activity::kVerifyJob:
      return "verifying";
  }
  return "?";
}

// A job's report_path: its index.html, or null (and a warning in the log).
template <typename Job>
json ReportPath(const Job& job, const ReportOutcome& report) {
  if (report.index.empty()) {
    spdlog::warn("job {}: {}", job.id, report.error);
    return nullptr;
  }
  return report.index.string();
}

json BusyWith(const HeadState& s) { return s.busy ? json(ToString(*s.busy)) : json(nullptr); }

// What `point` aims at: a pixel (with an optional depth) or a world point.
Result<calib::Target> PointTarget(const json& params) {
  if (params.contains("pixel") == params.contains("world")) {
    return BadParams(
        "give either pixel [u, v] (seen from where the head is) or world [x, y, z] (metres, in "
        "the calibration's world frame)");
  }
  calib::Target target;
  if (params.contains("pixel")) {
    auto pixel = Numbers(params, "pixel", 2, 1e6, "[u, v], two finite numbers of pixels");
    if (!pixel) return pixel.error();
    target.pixel = Eigen::Vector2d((*pixel)(0), (*pixel)(1));
    auto depth = OptNumber(params, "depth_m");
    if (!depth) return depth.error();
    if (*depth && !(**depth > 0 && **depth <= kMaxDepthM)) {
      return BadParams(
          "depth_m must be a distance along the optical axis of more than 0 and at most " +
          std::to_string(static_cast<int>(kMaxDepthM)) + " m (1000 km); got " +
          params["depth_m"].dump());
    }
    target.depth_m = *depth;
  } else {
    if (params.contains("depth_m")) return BadParams("depth_m goes with pixel, not world");
    auto world = Numbers(params, "world", 3, 1e6, "[x, y, z], three finite numbers of metres");
    if (!world) return world.error();
    target.world = Eigen::Vector3d((*world)(0), (*world)(1), (*world)(2));
  }
  return target;
}

}  // namespace

const char* Service::ToString(JobState state) {
  switch (state) {
    case JobState::kQueued:
      return "queued";
    case JobState::kRunning:
      return "running";
    case JobState::kDone:
      return "done";
    case JobState::kFailed:
      return "failed";
    case JobState::kCancelled:
      return "cancelled";
  }
  return "?";
}

protocol::RpcError ToRpcError(const Error& error) {
  return {protocol::RpcCodeFor(error.code), error.message,
          json{{"error", std::string(ToString(error.code))}}};
}

Service::Service(asio::io_context& io, Config config, std::unique_ptr<Head> head, Store store)
    : io_(io),
      config_(std::move(config)),
      head_(std::move(head)),
      store_(std::move(store)),
      methods_{{"status", {&Service::GetStatus, true}},
               {"move", {&Service::Move, false}},
               {"stop", {&Service::Stop, false}},
               {"home", {&Service::Home, false}},
               {"capture", {&Service::Capture, false}},
               {"calibrate", {&Service::Calibrate, false}},
               {"verify", {&Service::Verify, false}},
               {"point", {&Service::Point, false}},
               {"job.get", {&Service::JobGet, true}},
               {"job.cancel", {&Service::JobCancel, false}},
               {"calibration.get", {&Service::CalibrationGet, true}},
               {"calibration.export", {&Service::CalibrationExport, true}},
               {"calibration.report", {&Service::CalibrationReport, true}},
               {"calibration.plan", {&Service::CalibrationPlan, false}},
               {"calibration.list", {&Service::CalibrationList, true}},
               {"calibration.use", {&Service::CalibrationUse, false}},
               {"calibration.compare", {&Service::CalibrationCompare, true}},
               {"calibration.history", {&Service::CalibrationHistory, true}},
               {"subscribe", {&Service::Subscribe, true}}} {
  job_reserved_ = store_.LastJob();  // numbers go on across restarts
  next_job_ = job_reserved_ + 1;
  if (auto current = store_.Current(); current) {
    calibration_ = json::parse(calib::CalibrationToJson(*current));
  } else if (current.error().code != ErrorCode::kNotFound) {
    // Kept, not overwritten by the next calibration: someone may want it.
    auto aside = store_.SetAsideCalibration();
    calibration_set_aside_ =
        (aside ? "moved to " + aside->string() : "left in place (" + aside.error().message + ")") +
        ": " + current.error().message;
    spdlog::warn("the current calibration cannot be read, starting without one; it was {}",
                 calibration_set_aside_);
  }
  head_->OnPosition([this](const HeadState& state) {
    asio::post(io_, [this, state] { Publish("position", PositionJson(state)); });
  });
}

Service::~Service() {
  head_->OnPosition(nullptr);
  worker_.Join();
  planning_.Join();
  halter_.Join();  // a halt still owed is done first
}

void Service::Shutdown() {
  {
    std::lock_guard lock(jobs_mu_);
    if (current_job_) {
      current_job_->stay = true;
      current_job_->cancel = true;
    }
  }
  Halt([](const Status& s) {
    if (!s) spdlog::warn("stopping the motors: {}", s.error().message);
  });
}

// Halts asked for while a Stop runs wait for the next one, which the first
// of them posts: one Stop serves them all.
void Service::Halt(std::function<void(const Status&)> halted) {
  bool first = false;
  {
    std::lock_guard lock(halt_mu_);
    first = halt_waiters_.empty();
    halt_waiters_.push_back(std::move(halted));
  }
  if (first) halter_.Post([this] { RunHalt(); });
}

void Service::RunHalt() {
  std::vector<std::function<void(const Status&)>> waiters;
  {
    std::lock_guard lock(halt_mu_);
    waiters.swap(halt_waiters_);
  }
  const Status halted = head_->Stop();
  for (auto& waiter : waiters) {
    asio::post(io_, [waiter = std::move(waiter), halted] { waiter(halted); });
  }
}

void Service::OnWorker(std::function<Result<json>()> work, Done done) {
  On(worker_, std::move(work), std::move(done));
}

void Service::On(WorkerThread& thread, std::function<Result<json>()> work, Done done) {
  thread.Post([this, work = std::move(work), done = std::move(done)]() mutable {
    auto result = std::make_shared<Result<json>>(MakeError(ErrorCode::kInternal, ""));
    try {
      *result = work();
    } catch (const std::exception& e) {
      spdlog::error("hardware work failed inside the daemon: {}", e.what());
      *result = MakeError(ErrorCode::kInternal, std::string("failed inside the daemon (") +
                                                    e.what() + "); please report it");
    }
    work = nullptr;  // releases what it held (a Lease) before the client hears back
    asio::post(io_, [done = std::move(done), result] { done(std::move(*result)); });
  });
}

void Service::Connected(const std::shared_ptr<Client>& client) { clients_.push_back(client); }

void Service::Disconnected(const Client* client) {
  std::erase_if(clients_, [&](const std::weak_ptr<Client>& w) {
    auto c = w.lock();
    return !c || c.get() == client;
  });
}

void Service::Publish(const std::string& topic, json event) {
  event["topic"] = topic;
  std::string line;
  for (const auto& w : clients_) {
    auto c = w.lock();
    if (!c || c->topics.count(topic) == 0) continue;
    if (line.empty()) line = protocol::NotificationLine("event", event);
    c->Send(line);
  }
}

std::string Service::MethodNames(const std::function<bool(const Method&)>& which) const {
  std::string names;
  for (const auto& [name, method] : methods_) {
    if (which(method)) names += (names.empty() ? "" : ", ") + name;
  }
  return names;
}

void Service::HandleLine(const std::shared_ptr<Client>& client, std::string_view line) {
  auto parsed = protocol::ParseRequest(line);
  if (auto* rejection = std::get_if<protocol::Rejection>(&parsed)) {
    client->Send(protocol::ErrorLine(rejection->id, rejection->error));
    return;
  }
  auto request = std::get<protocol::Request>(std::move(parsed));
  auto it = methods_.find(request.method);
  if (it == methods_.end()) {
    if (!request.notification) {
      client->Send(protocol::ErrorLine(
          request.id, {protocol::kMethodNotFound,
                       "unknown method \"" + request.method + "\"; the methods are " +
                           MethodNames([](const Method&) { return true; }),
                       nullptr}));
    }
    return;
  }
  spdlog::debug("pid {} uid {}: {}", client->pid, client->uid, request.method);
  if (client->read_only && !it->second.read_only) {
    spdlog::warn("refused {} to pid {} uid {}: read-only group", request.method, client->pid,
                 client->uid);
    if (!request.notification) {
      client->Send(protocol::ErrorLine(
          request.id,
          {protocol::kForbidden,
           "forbidden: your group (" + config_.server.readonly_group + ") may only call " +
               MethodNames([](const Method& m) { return m.read_only; }),
           json{{"error", "forbidden"}}}));
    }
    return;
  }
  std::weak_ptr<Client> weak = client;
  Done done = [weak, id = request.id, notification = request.notification](Result<json> r) {
    auto c = weak.lock();
    if (!c || notification) return;
    c->Send(r ? protocol::ResultLine(id, *r) : protocol::ErrorLine(id, ToRpcError(r.error())));
  };
  // A bug must cost one request, never the daemon.
  try {
    (this->*(it->second.handler))(request.params, client, done);
  } catch (const std::exception& e) {
    spdlog::error("{} failed inside the daemon: {}", request.method, e.what());
    done(MakeError(ErrorCode::kInternal, request.method + " failed inside the daemon (" + e.what() +
                                             "); please report it"));
  }
}

json Service::PositionJson(const HeadState& s) const {
  const drivers::StepSize step = head_->Resolution();
  return {{"pan_steps", s.steps.pan},
          {"tilt_steps", s.steps.tilt},
          {"pan_deg", drivers::DegreesFromSteps(s.steps.pan, step.pan_deg)},
          {"tilt_deg", drivers::DegreesFromSteps(s.steps.tilt, step.tilt_deg)},
          {"moving", s.moving}};
}

json Service::JobJson(const Job& job) const {
  json j = {{"job", job.id},
            {"kind", job.kind},
            {"state", ToString(job.state)},
            {"created", job.created},
            {"progress", job.stages == 0 ? 0.0
                         : job.state == JobState::kDone
                             ? 1.0
                             : std::max(0, job.stage - 1) / static_cast<double>(job.stages)},
            {"step", {{"index", job.stage}, {"of", job.stages}, {"what", job.what}}}};
  if (job.state == JobState::kDone) j["result"] = job.result;
  if (job.error) {
    j["error"] = {
        {"code", job.error->code}, {"message", job.error->message}, {"data", job.error->data}};
  }
  return j;
}

void Service::GetStatus(const json& params, const std::shared_ptr<Client>&, Done done) {
  if (Status s = OnlyKnown(params, {}); !s) return done(s.error());
  const HeadState state = head_->State();
  json j = PositionJson(state);
  j["state"] = StateOf(state);
  j["busy_with"] = BusyWith(state);
  j["fault"] = !state.fault.empty()         ? json(state.fault)
               : !state.camera_gone.empty() ? json("the camera is gone: " + state.camera_gone)
                                            : json(nullptr);
  j["gone"] = json::array();
  if (state.unit_gone) j["gone"].push_back("pan_tilt");
  if (!state.camera_gone.empty()) j["gone"].push_back("camera");
  j["pan_tilt"] = head_->DescribeUnit();
  j["camera"] = head_->DescribeCamera();
  {
    std::lock_guard lock(calibration_mu_);
    j["calibration"] = calibration_.is_null()
                           ? json{{"present", false}, {"created", nullptr}, {"rms_px", nullptr}}
                           : json{{"present", true},
                                  {"created", calibration_["created"]},
                                  {"rms_px", calibration_["rms_px"]},
                                  {"session", calibration_.value("session", json(nullptr))}};
    j["calibration"]["set_aside"] =
        calibration_set_aside_.empty() ? json(nullptr) : json(calibration_set_aside_);
  }
  {
    std::lock_guard lock(jobs_mu_);
    j["job"] = current_job_ ? JobJson(*current_job_) : json(nullptr);
  }
  j["clients"] = clients_.size();
  j["version"] = kVersion;
  done(j);
}

void Service::Move(const json& params, const std::shared_ptr<Client>&, Done done) {
  if (Status s =
          OnlyKnown(params, {"pan_deg", "tilt_deg", "pan_steps", "tilt_steps", "relative", "wait"});
      !s) {
    return done(s.error());
  }
  auto pan_deg = OptNumber(params, "pan_deg");
  auto tilt_deg = OptNumber(params, "tilt_deg");
  auto pan_steps = OptSteps(params, "pan_steps");
  auto tilt_steps = OptSteps(params, "tilt_steps");
  auto relative = OptBool(params, "relative", false);
  auto wait = OptBool(params, "wait", true);
  for (const Error* e :
       {pan_deg ? nullptr : &pan_deg.error(), tilt_deg ? nullptr : &tilt_deg.error(),
        pan_steps ? nullptr : &pan_steps.error(), tilt_steps ? nullptr : &tilt_steps.error(),
        relative ? nullptr : &relative.error(), wait ? nullptr : &wait.error()}) {
    if (e != nullptr) return done(*e);
  }
  if ((*pan_deg && *pan_steps) || (*tilt_deg && *tilt_steps)) {
    return done(BadParams("give each axis in degrees or in steps, not both"));
  }
  if (!*pan_deg && !*pan_steps && !*tilt_deg && !*tilt_steps) {
    return done(BadParams("give pan_deg or pan_steps, tilt_deg or tilt_steps (or both axes)"));
  }
  for (const auto& d : {*pan_deg, *tilt_deg}) {
    if (d && std::abs(*d) > 720) return done(BadParams("an angle beyond +-720 degrees is a typo"));
  }
  auto lease = head_->Acquire({Activity::kMove});
  if (!lease) return done(lease.error());
  const drivers::StepSize step = head_->Resolution();
  auto axis = [](const std::optional<double>& deg, const std::optional<long>& steps,
                 double step_deg) -> std::optional<long> {
    if (deg) return drivers::StepsFromDegrees(*deg, step_deg);
    return steps;
  };
  const std::optional<long> pan = axis(*pan_deg, *pan_steps, step.pan_deg);
  const std::optional<long> tilt = axis(*tilt_deg, *tilt_steps, step.tilt_deg);
  auto shared = std::make_shared<Lease>(std::move(*lease));
  // Without wait the reply goes at once, and the lease is held until the
  // move ends: another move meanwhile is busy.
  auto reply = std::make_shared<Done>(std::move(done));
  OnWorker(
      [this, shared, pan, tilt, rel = *relative, wait_for = *wait, reply]() -> Result<json> {
        auto now = head_->Position(*shared);
        if (!now) return now.error();
        Steps target = *now;
        if (pan) target.pan = rel ? now->pan + *pan : *pan;
        if (tilt) target.tilt = rel ? now->tilt + *tilt : *tilt;
        auto reached = head_->Move(*shared, target, wait_for);
        if (!reached) return reached.error();
        HeadState s = head_->State();
        s.steps = *reached;
        json j = PositionJson(s);
        if (wait_for) return j;
        j["moving"] = true;
        j["target"] = true;
        asio::post(io_, [answer = std::move(*reply), j] { answer(j); });
        *reply = nullptr;  // answered; the worker's result goes nowhere
        if (auto at = head_->AwaitStopped(*shared); !at) {
          spdlog::warn("move to pan {} tilt {} steps: {}", target.pan, target.tilt,
                       at.error().message);
        }
        return json(nullptr);
      },
      [reply](Result<json> r) {
        if (*reply) (*reply)(std::move(r));
      });
}

void Service::Stop(const json& params, const std::shared_ptr<Client>&, Done done) {
  if (Status s = OnlyKnown(params, {}); !s) return done(s.error());
  {
    std::lock_guard lock(jobs_mu_);
    if (current_job_) {
      current_job_->stay = true;  // a stop means stay where halted
      current_job_->cancel = true;
    }
  }
  // Reply once the halt went through and whatever held the head has let go
  // (a move's wait, a job's last step), so that the next request finds it
  // free; at most 0.8 s (a reset the unit finishes first may hold it
  // longer: the reply says so). A halt that has not gone through within a
  // second is an error: the motors may still be moving.
  auto wait = std::make_shared<StopWait>(
      StopWait{asio::steady_timer(io_), asio::steady_timer(io_),
               std::chrono::steady_clock::now() + std::chrono::milliseconds(800), std::move(done)});
  wait->halt_wait.expires_after(std::chrono::seconds(1));
  wait->halt_wait.async_wait([wait](const asio::error_code& ec) {
    if (ec || !wait->done) return;
    spdlog::error("stop: the halt has not gone through to the pan-tilt unit within 1 s");
    std::exchange(wait->done, nullptr)(MakeError(
        ErrorCode::kTimeout,
        "the halt has not gone through to the pan-tilt unit within 1 s: the motors may still be "
        "moving; if they are, cut their power"));
  });
  Halt([this, wait](const ::pthead::Status& halted) {
    spdlog::info("stop requested: {}", halted ? "both axes halted" : halted.error().message);
    if (!wait->done) return;  // answered already: the halt came too late
    wait->halt_wait.cancel();
    if (!halted) return std::exchange(wait->done, nullptr)(halted.error());
    ReplyWhenFree(wait);
  });
}

void Service::ReplyWhenFree(const std::shared_ptr<StopWait>& wait) {
  const HeadState state = head_->State();
  if (!state.busy || std::chrono::steady_clock::now() > wait->deadline) {
    json j = PositionJson(state);
    j["stopped"] = true;
    if (state.busy) j["busy_with"] = BusyWith(state);
    std::exchange(wait->done, nullptr)(j);
    return;
  }
  wait->timer.expires_after(std::chrono::milliseconds(2));
  wait->timer.async_wait([this, wait](const asio::error_code&) { ReplyWhenFree(wait); });
}

void Service::Home(const json& params, const std::shared_ptr<Client>&, Done done) {
  if (Status s = OnlyKnown(params, {}); !s) return done(s.error());
  auto lease = head_->Acquire({Activity::kHome});
  if (!lease) return done(lease.error());
  auto shared = std::make_shared<Lease>(std::move(*lease));
  OnWorker(
      [this, shared]() -> Result<json> {
        auto at = head_->Home(*shared);
        if (!at) return at.error();
        HeadState s = head_->State();
        s.steps = *at;
        return PositionJson(s);
      },
      std::move(done));
}

void Service::Capture(const json& params, const std::shared_ptr<Client>&, Done done) {
  if (Status s = OnlyKnown(params, {"path"}); !s) return done(s.error());
  std::string requested;
  if (params.contains("path")) {
    if (!params["path"].is_string()) return done(BadParams("path must be a string"));
    requested = params["path"].get<std::string>();
  }
  auto path = store_.CapturePath(requested);
  if (!path) return done(path.error());
  auto lease = head_->Acquire({Activity::kCapture});
  if (!lease) return done(lease.error());
  auto shared = std::make_shared<Lease>(std::move(*lease));
  OnWorker(
      [this, shared, file = *path]() -> Result<json> {
        auto frame =
            head_->FrameAfter(*shared, drivers::MonotonicNowNs(),
                              std::chrono::milliseconds(config_.sequence.frame_timeout_ms));
        if (!frame) return frame.error();
        if (Status s = Store::SaveImage(file, frame->image); !s) return s.error();
        json j = {{"path", file.string()},
                  {"width", frame->image.cols},
                  {"height", frame->image.rows},
                  {"bit_depth", frame->image.depth() == CV_16U ? 16 : 8},
                  {"exposure_start_ns", frame->exposure_start_ns},
                  {"timestamp", pthead::NowIso8601()},
                  {"chart_found", false}};
        if (config_.chart.type == calib::Chart::Type::kChessboard) {
          auto corners = calib::DetectChessboard(calib::ToGrey8(frame->image), config_.chart.cols,
                                                 config_.chart.rows);
          j["chart_found"] = corners.ok();
          if (!corners) j["chart_reason"] = corners.error().message;
        }
        return j;
      },
      std::move(done));
}

// calibrate's sequence from its params over the config's: the motions (or
// "planned", which views, max_seconds and objective go with), method,
// model, kinematics, settle_ms and frames_per_view.
Result<SequenceSpec> Service::CalibrateSpec(const json& params, bool planned) const {
  SequenceSpec spec(config_.sequence);
  std::string method(calib::ToString(config_.sequence.method));
  std::string model(calib::ToString(config_.sequence.model));
  std::string kinematics(calib::ToString(config_.calibration.kinematics));
  if (params.contains("motions") && !planned) {
    if (params["motions"].is_string()) {
      return BadParams("motions must be a list of motions or \"planned\", got " +
                       params["motions"].dump());
    }
    auto m = MotionsFromJson(params["motions"], "motions");
    if (!m) return BadParams(m.error().message);
    spec.motions = *m;
  }
  for (const char* key : {"views", "max_seconds", "objective"}) {
    if (!planned && params.contains(key)) {
      return BadParams(std::string(key) + " goes with \"motions\": \"planned\"");
    }
  }
  for (auto [key, out] : {std::pair{"method", &method}, std::pair{"model", &model},
                          std::pair{"kinematics", &kinematics}}) {
    if (!params.contains(key)) continue;
    if (!params[key].is_string()) return BadParams(std::string(key) + " must be a string");
    *out = params[key].get<std::string>();
  }
  if (Status s = IntegerIn(params, "settle_ms", 0, 60000, &spec.settle_ms); !s) return s.error();
  if (Status s =
          IntegerIn(params, "frames_per_view", 1, calib::kMaxFramesPerView, &spec.frames_per_view);
      !s) {
    return s.error();
  }
  auto m = calib::ParseMethod(method);
  if (!m) return BadParams("method must be " + calib::MethodNames() + ", got \"" + method + "\"");
  auto cm = calib::ParseCameraModel(model);
  if (!cm) {
    return BadParams("model must be one of " + calib::CameraModelNames() + ", got \"" + model +
                     "\"");
  }
  auto km = calib::ParseKinematicsModel(kinematics);
  if (!km) {
    return BadParams("kinematics must be " + calib::KinematicsModelNames() + ", got \"" +
                     kinematics + "\"");
  }
  spec.solve.method = *m;
  spec.solve.model = *cm;
  spec.solve.kinematics = *km;
  spec.approach_deg = config_.sequence.ApproachDegFor(planned);
  spec.quality = QualityOptions();
  return spec;
}

void Service::Calibrate(const json& params, const std::shared_ptr<Client>&, Done done) {
  if (params.contains("target")) {
    if (params["target"] == "scene") return CalibrateScene(params, std::move(done));
    if (params["target"] != "chart") {
      return done(BadParams("target must be \"chart\" (the default) or \"scene\", got " +
                            params["target"].dump()));
    }
  }
  if (Status s =
          OnlyKnown(params, {"target", "motions", "method", "model", "kinematics", "settle_ms",
                             "frames_per_view", "views", "max_seconds", "objective"});
      !s) {
    return done(s.error());
  }
  const bool planned = params.contains("motions") && params["motions"] == "planned";
  auto read = CalibrateSpec(params, planned);
  if (!read) return done(read.error());
  const SequenceSpec& spec = *read;
  const std::string solving = "method " + std::string(calib::ToString(spec.solve.method)) +
                              ", model " + std::string(calib::ToString(spec.solve.model)) +
                              ", kinematics " + std::string(calib::ToString(spec.solve.kinematics));
  if (planned) {
    PlanSpec plan = PlanFor(spec);
    if (Status s = ReadPlanParams(params, &plan); !s) return done(s.error());
    const bool estimate = CurrentChartCalibration("").ok();
    const int stages = (estimate ? 0 : SequenceStages(3)) + 1 + SequenceStages(plan.views);
    StartJob(
        "calibrate", stages,
        "calibration on " + std::to_string(plan.views) + " planned views (objective " +
            std::string(calib::ToString(plan.objective)) + "), " + solving,
        [this, spec, plan](const Lease& lease, const Job& job,
                           const Sequencer::OnProgress& progress) -> Result<json> {
          return PlannedWork(lease, job, progress, plan, spec);
        },
        std::move(done));
    return;
  }
  StartJob(
      "calibrate", SequenceStages(static_cast<int>(spec.motions.size()) + 1),
      "calibration with " + std::to_string(spec.motions.size()) + " motions, " + solving,
      [this, spec](const Lease& lease, const Job& job,
                   const Sequencer::OnProgress& progress) -> Result<json> {
        Sequencer sequencer(*head_, store_, config_.chart);
        auto result = sequencer.Run(lease, spec, progress, job.cancel, job.stay);
        if (!result) return result.error();
        return Adopt(*result, job);
      },
      std::move(done));
}

calib::QualityOptions Service::QualityOptions() const {
  calib::QualityOptions q = config_.quality;
  const drivers::StepLimits limits = head_->Limits();
  const drivers::StepSize step = head_->Resolution();
  q.pan_min_deg = drivers::DegreesFromSteps(limits.pan_min, step.pan_deg);
  q.pan_max_deg = drivers::DegreesFromSteps(limits.pan_max, step.pan_deg);
  q.tilt_min_deg = drivers::DegreesFromSteps(limits.tilt_min, step.tilt_deg);
  q.tilt_max_deg = drivers::DegreesFromSteps(limits.tilt_max, step.tilt_deg);
  return q;
}

json Service::Adopt(const SequenceResult& result, const Job& job) {
  json doc = json::parse(calib::CalibrationToJson(result.calibration));
  {
    std::lock_guard lock(calibration_mu_);
    calibration_ = doc;
  }
  const auto views = static_cast<double>(result.calibration.solution.pan_tilt.size());
  if (views > 0) finish_s_per_view_ = result.finish_seconds / views;
  if (result.vision_settle_ms) vision_settle_ms_ = *result.vision_settle_ms;
  spdlog::info(
      "job {}: done in {:.2f} s ({:.2f} s after the last frame), rms {:.3f} px, saved to {}",
      job.id, result.seconds, result.finish_seconds, result.calibration.solution.report.rms_px,
      store_.CalibrationPath().string());
  doc["session_path"] = result.session.string();
  doc["report_path"] = ReportPath(job, result.report);
  doc["seconds"] = result.seconds;
  if (result.minimum_seconds) doc["minimum_seconds"] = *result.minimum_seconds;
  return doc;
}

void Service::Verify(const json& params, const std::shared_ptr<Client>&, Done done) {
  if (params.contains("target")) {
    if (params["target"] == "scene") return VerifyScene(params, std::move(done));
    if (params["target"] != "chart") {
      return done(BadParams("target must be \"chart\" (the default) or \"scene\", got " +
                            params["target"].dump()));
    }
  }
  if (Status s = OnlyKnown(params, {"target", "views", "settle_ms", "tolerance"}); !s) {
    return done(s.error());
  }
  VerifySpec spec(config_.sequence);
  // A session has at least 3 views (files.md): the verify's is one too.
  if (Status s = IntegerIn(params, "views", calib::kMinVerifyViews, 32, &spec.views); !s) {
    return done(s.error());
  }
  if (Status s = IntegerIn(params, "settle_ms", 0, 60000, &spec.settle_ms); !s) {
    return done(s.error());
  }
  spec.approach_deg = config_.sequence.ApproachDegFor(true);
  auto tolerance = OptNumber(params, "tolerance");
  if (!tolerance) return done(tolerance.error());
  if (*tolerance) {
    if (!(**tolerance >= 1 && **tolerance <= 100)) {
      return done(
          BadParams("tolerance must be a number from 1 to 100 (the factor above which a "
                    "calibration is worse than expected)"));
    }
    spec.tolerance = **tolerance;
  }
  auto calibration = CurrentChartCalibration("to verify");
  if (!calibration) return done(calibration.error());
  spec.frames_per_view = calibration->frames_per_view;
  StartJob(
      "verify", VerifyStages(spec.views), "verify on " + std::to_string(spec.views) + " new views",
      [this, spec, calibration = std::move(*calibration)](
          const Lease& lease, const Job& job,
          const Sequencer::OnProgress& progress) -> Result<json> {
        Sequencer sequencer(*head_, store_, config_.chart);
        auto result = sequencer.Verify(lease, spec, calibration, progress, job.cancel, job.stay);
        if (!result) return result.error();
        const calib::Verification& v = result->verification;
        spdlog::info("job {}: {} in {:.2f} s: rms {:.3f} px against {:.3f} expected, factor {:.2f}",
                     job.id, v.ok ? "verified" : "worse than expected", result->seconds, v.rms_px,
                     v.expected_rms_px, v.factor);
        json j = calib::ToJson(v);
        for (size_t k = 0; k < j["views"].size() && k < result->images.size(); ++k) {
          j["views"][k]["image"] = result->images[k];
        }
        j["calibration"] = calibration.created;
        j["warnings"] = result->warnings;
        for (const std::string& w : result->warnings) spdlog::warn("job {}: {}", job.id, w);
        j["session_path"] = result->session.string();
        j["report_path"] = ReportPath(job, result->report);
        j["seconds"] = result->seconds;
        return j;
      },
      std::move(done));
}

void Service::StartJob(const std::string& kind, int stages, const std::string& description,
                       JobWork work, Done done, bool reply_at_end) {
  std::shared_ptr<Job> job;
  {
    std::lock_guard lock(jobs_mu_);
    job = std::make_shared<Job>();
    job->id = next_job_;
    job->kind = kind;
  }
  auto lease = head_->Acquire({kind == "verify" ? Activity::kVerifyJob : Activity::kJob, job->id});
  if (!lease) return done(lease.error());
  ReserveJobNumbers(job->id);
  RegisterJob(job, stages);
  spdlog::info("job {}: {}", job->id, description);
  auto shared = std::make_shared<Lease>(std::move(*lease));
  auto publish = [this, job] {
    json j;
    {
      std::lock_guard lock(jobs_mu_);
      j = JobJson(*job);
    }
    asio::post(io_, [this, j] { Publish("job", j); });
  };
  OnWorker(
      [this, shared, job, work = std::move(work), publish, reply_at_end]() mutable -> Result<json> {
        {
          std::lock_guard lock(jobs_mu_);
          job->state = JobState::kRunning;
        }
        auto result = work(*shared, *job, [&](const Progress& p) {
          {
            std::lock_guard lock(jobs_mu_);
            job->stage = p.stage;
            job->stages = p.stages;
            job->what = p.what;
          }
          spdlog::info("job {}: step {} of {}: {}", job->id, p.stage, p.stages, p.what);
          publish();
        });
        RecordOutcome(job, &result);
        shared.reset();  // the head is free before anyone hears the job ended
        publish();
        if (!reply_at_end) return json(nullptr);
        std::lock_guard lock(jobs_mu_);
        if (job->state == JobState::kDone) return job->result;
        return result;
      },
      reply_at_end ? std::move(done) : Done([](Result<json>) {}));
  if (reply_at_end) return;
  json j;
  {
    std::lock_guard lock(jobs_mu_);
    j = {{"job", job->id}, {"kind", job->kind}, {"state", ToString(job->state)}};
  }
  done(j);
}

// On disk before anyone hears the number, so that a kill -9 right after the
// reply never lets it name a second job: reserved a block at a time, one
// write (and its fsync) every kJobsReserved jobs on the IO thread.
void Service::ReserveJobNumbers(int id) {
  if (id <= job_reserved_) return;
  if (Status saved = store_.SaveLastJob(id + kJobsReserved - 1); saved) {
    job_reserved_ = id + kJobsReserved - 1;
  } else {
    spdlog::warn("job {}: its number may be given again after a restart: {}", id,
                 saved.error().message);
  }
}

void Service::RegisterJob(const std::shared_ptr<Job>& job, int stages) {
  std::lock_guard lock(jobs_mu_);
  ++next_job_;
  job->created = pthead::NowIso8601();
  job->stages = stages;
  job->what = "queued";
  jobs_[job->id] = job;
  while (jobs_.size() > kJobsKept) jobs_.erase(jobs_.begin());
  current_job_ = job;
}

void Service::RecordOutcome(const std::shared_ptr<Job>& job, Result<json>* result) {
  {
    std::lock_guard lock(jobs_mu_);
    if (*result) {
      job->state = JobState::kDone;
      job->what = "done";
      job->result = std::move(**result);
    } else {
      job->state =
          result->error().code == ErrorCode::kCancelled ? JobState::kCancelled : JobState::kFailed;
      job->error = ToRpcError(result->error());
    }
    if (current_job_ == job) current_job_.reset();
  }
  if (!*result) spdlog::warn("job {}: {}", job->id, result->error().message);
}

Result<std::shared_ptr<Service::Job>> Service::FindJob(const json& params) {
  if (Status s = OnlyKnown(params, {"job"}); !s) return s.error();
  if (!params.contains("job") || !params["job"].is_number_integer()) {
    return BadParams("job must be the job's number, as calibrate returned it");
  }
  std::lock_guard lock(jobs_mu_);
  auto it = jobs_.find(params["job"].get<int>());
  if (it == jobs_.end()) {
    return MakeError(ErrorCode::kNotFound, "there is no job " + params["job"].dump() +
                                               " (the daemon keeps the last " +
                                               std::to_string(kJobsKept) + ")");
  }
  return it->second;
}

void Service::JobGet(const json& params, const std::shared_ptr<Client>&, Done done) {
  auto job = FindJob(params);
  if (!job) return done(job.error());
  std::lock_guard lock(jobs_mu_);
  done(JobJson(**job));
}

void Service::JobCancel(const json& params, const std::shared_ptr<Client>&, Done done) {
  auto job = FindJob(params);
  if (!job) return done(job.error());
  (*job)->cancel = true;
  std::lock_guard lock(jobs_mu_);
  const bool active = (*job)->state == JobState::kQueued || (*job)->state == JobState::kRunning;
  done(json{{"job", (*job)->id}, {"state", ToString((*job)->state)}, {"cancelling", active}});
}

Result<calib::CalibrationFile> Service::CurrentCalibration(const std::string& purpose) const {
  json doc;
  {
    std::lock_guard lock(calibration_mu_);
    doc = calibration_;
  }
  if (doc.is_null()) {
    return MakeError(ErrorCode::kNotFound, "there is no calibration " + purpose +
                                               " yet: run one with `ptheadctl calibrate`");
  }
  return calib::CalibrationFromDocument(doc, store_.CalibrationPath().string());
}

void Service::Point(const json& params, const std::shared_ptr<Client>&, Done done) {
  if (Status s = OnlyKnown(params, {"pixel", "depth_m", "world"}); !s) return done(s.error());
  auto parsed = PointTarget(params);
  if (!parsed) return done(parsed.error());
  calib::Target target = *parsed;
  auto calibration = target.world ? CurrentChartCalibration("to point at a world point with")
                                  : CurrentCalibration("to point with");
  if (!calibration) return done(calibration.error());
  // A scene's calibration has no chart plane: a pixel without a depth is
  // aimed at as far as a depth may be (1000 km: at infinity, to 1e-7 rad).
  if (calibration->target == calib::CalibrationFile::Target::kScene && target.pixel &&
      !target.depth_m) {
    target.depth_m = kMaxDepthM;
  }
  if (const calib::ImageSize size = calibration->image_size;
      target.pixel && (target.pixel->x() < 0 || target.pixel->x() > size.width ||
                       target.pixel->y() < 0 || target.pixel->y() > size.height)) {
    return done(BadParams("pixel " + params["pixel"].dump() + " is outside the " +
                          std::to_string(size.width) + "x" + std::to_string(size.height) +
                          " image: u must be 0 to " + std::to_string(size.width) + ", v 0 to " +
                          std::to_string(size.height)));
  }
  auto lease = head_->Acquire({Activity::kMove});
  if (!lease) return done(lease.error());
  auto shared = std::make_shared<Lease>(std::move(*lease));
  OnWorker(
      [this, shared, target, lens = calibration->lens,
       model = calib::PointingModelOf(calibration->solution)]() -> Result<json> {
        const drivers::StepSize step = head_->Resolution();
        auto angles = [&](const Steps& s) {
          return calib::PanTilt{calib::DegToRad(drivers::DegreesFromSteps(s.pan, step.pan_deg)),
                                calib::DegToRad(drivers::DegreesFromSteps(s.tilt, step.tilt_deg))};
        };
        auto now = head_->Position(*shared);
        if (!now) return now.error();
        const calib::PanTilt here = angles(*now);
        auto point = calib::TargetInBase(model, model.calibration, target, here);
        if (!point) return point.error();
        auto aim = calib::AimAt(model.calibration, *point);
        if (!aim) return aim.error();
        auto reached = head_->Move(
            *shared,
            head_->StepsFromDegrees(calib::RadToDeg(aim->pan_rad), calib::RadToDeg(aim->tilt_rad)),
            true);
        if (!reached) return reached.error();
        // Reply once the head has settled, as a calibration's views wait: the
        // caller then looks at the point.
        std::this_thread::sleep_for(std::chrono::milliseconds(config_.sequence.settle_ms));
        auto predicted = calib::Predict(model, target, here, angles(*reached));
        if (!predicted) return predicted.error();
        HeadState s = head_->State();
        s.steps = *reached;
        return json{
            {"position", PositionJson(s)},
            {"predicted_pixel", {predicted->pixel.x(), predicted->pixel.y()}},
            {"predicted_error_px",
             std::isfinite(predicted->error_px) ? json(predicted->error_px) : json(nullptr)},
            {"target_base_m", {point->x(), point->y(), point->z()}},
            {"warnings", LensWarnings(lens, head_->Lens(*shared))}};
      },
      std::move(done));
}

void Service::CalibrationGet(const json& params, const std::shared_ptr<Client>&, Done done) {
  if (Status s = OnlyKnown(params, {}); !s) return done(s.error());
  std::lock_guard lock(calibration_mu_);
  if (calibration_.is_null()) {
    return done(MakeError(ErrorCode::kNotFound,
                          "there is no calibration yet: run one with `ptheadctl calibrate`"));
  }
  done(calibration_);
}

void Service::CalibrationExport(const json& params, const std::shared_ptr<Client>&, Done done) {
  if (Status s = OnlyKnown(params, {"format", "camera_name", "parent_frame", "child_frame"}); !s) {
    return done(s.error());
  }
  const json format = params.value("format", json());
  const auto parsed =
      format.is_string() ? calib::ParseExportFormat(format.get<std::string>()) : std::nullopt;
  if (!parsed) {
    return done(
        BadParams("format must be " + calib::ExportFormatNames() + ", got " + format.dump()));
  }
  calib::ExportOptions names;
  for (auto [key, out] : {std::pair{"camera_name", &names.camera_name},
                          std::pair{"parent_frame", &names.parent_frame},
                          std::pair{"child_frame", &names.child_frame}}) {
    if (!params.contains(key)) continue;
    if (!params[key].is_string()) return done(BadParams(std::string(key) + " must be a string"));
    *out = params[key].get<std::string>();
  }
  auto calibration = CurrentCalibration("to export");
  if (!calibration) return done(calibration.error());
  auto text = calib::Export(*calibration, *parsed, names);
  if (!text) return done(text.error());
  done(json{{"format", std::string(calib::ToString(*parsed))}, {"text", *text}});
}

void Service::CalibrationReport(const json& params, const std::shared_ptr<Client>&, Done done) {
  if (Status s = OnlyKnown(params, {}); !s) return done(s.error());
  auto calibration = CurrentCalibration("to report on");
  if (!calibration) return done(calibration.error());
  const std::filesystem::path index = store_.dir() / calibration->session / "report" / "index.html";
  std::error_code ec;
  if (calibration->session.empty() || !std::filesystem::exists(index, ec)) {
    return done(MakeError(ErrorCode::kNotFound,
                          "the current calibration has no report (its session has none, or was "
                          "removed): calibrate again to make one"));
  }
  done(json{{"path", index.string()}});
}

void Service::Subscribe(const json& params, const std::shared_ptr<Client>& client, Done done) {
  if (Status s = OnlyKnown(params, {"topics"}); !s) return done(s.error());
  const json& topics = params.contains("topics") ? params["topics"] : json();
  if (!topics.is_array() || topics.empty()) {
    return done(BadParams("topics must be a list of \"position\", \"job\" and \"log\""));
  }
  std::set<std::string> wanted;
  for (const json& t : topics) {
    if (!t.is_string() || (t != "position" && t != "job" && t != "log")) {
      return done(BadParams("unknown topic " + t.dump() + "; the topics are position, job, log"));
    }
    wanted.insert(t.get<std::string>());
  }
  client->topics.insert(wanted.begin(), wanted.end());
  done(json{{"topics", client->topics}});
}

std::string Service::Summary() const {
  const HeadState s = head_->State();
  std::string text = std::string(StateOf(s)) + ", pan " + std::to_string(s.steps.pan) + " tilt " +
                     std::to_string(s.steps.tilt) + " steps";
  std::lock_guard lock(calibration_mu_);
  text += calibration_.is_null() ? ", not calibrated" : ", calibrated";
  return text;
}

}  // namespace pthead::daemon
