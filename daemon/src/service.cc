#include "pthead/daemon/service.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <asio/post.hpp>
#include <asio/steady_timer.hpp>
#include <cmath>
#include <string_view>
#include <utility>

#include "pthead/calib/detect.h"
#include "pthead/calib/exports.h"
#include "pthead/calib/files.h"
#include "pthead/calib/json_io.h"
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

Error BadParams(const std::string& message) {
  return MakeError(ErrorCode::kInvalidArgument, message);
}

// Refuses members a method does not know: a typo must not be ignored.
Status OnlyKnown(const json& params, std::initializer_list<std::string_view> known) {
  const auto unknown = calib::json_io::FirstUnknownMember(params, known);
  if (!unknown) return {};
  return BadParams(
      "unknown parameter \"" + unknown->name + "\"" +
      (unknown->nearest.empty() ? "" : "; did you mean \"" + unknown->nearest + "\"?") +
      (known.size() == 0 ? std::string("; this method takes none")
                         : "; this method takes " + calib::json_io::NameList(known)));
}

Result<std::optional<double>> OptNumber(const json& params, const char* key) {
  if (!params.contains(key)) return std::optional<double>();
  const json& v = params[key];
  if (!v.is_number() || !std::isfinite(v.get<double>())) {
    return BadParams(std::string(key) + " must be a finite number, got " + v.dump());
  }
  return std::optional<double>(v.get<double>());
}

// An optional integer member within [lo, hi], into *out when present.
Status IntegerIn(const json& params, const char* key, long lo, long hi, int* out) {
  if (!params.contains(key)) return {};
  const json& v = params[key];
  if (!v.is_number_integer() || v.get<long>() < lo || v.get<long>() > hi) {
    return BadParams(std::string(key) + " must be an integer from " + std::to_string(lo) + " to " +
                     std::to_string(hi) + ", got " + v.dump());
  }
  *out = v.get<int>();
  return {};
}

// calibration.plan's and a planned calibrate's parameters onto `plan`.
Status ReadPlanParams(const json& params, PlanSpec* plan) {
  // frames_per_view itself is read as the run's (PlanFor): given, it fixes the plan's.
  plan->frames_free = !params.contains("frames_per_view");
  // 3 at least: a session has at least 3 views (files.md).
  if (Status s = IntegerIn(params, "views", 3, 16, &plan->views); !s) return s;
  auto max_seconds = OptNumber(params, "max_seconds");
  if (!max_seconds) return max_seconds.error();
  if (*max_seconds) {
    if (!(**max_seconds > 0 && **max_seconds <= 3600)) {
      return BadParams("max_seconds must be a number of seconds above 0, at most 3600");
    }
    plan->max_seconds = **max_seconds;
  }
  if (params.contains("objective")) {
    const json& v = params["objective"];
    auto o = v.is_string() ? calib::ParseObjective(v.get<std::string>()) : std::nullopt;
    if (!o) {
      return BadParams("objective must be " + calib::ObjectiveNames() + ", got " + v.dump());
    }
    plan->objective = *o;
  }
  auto sigma = OptNumber(params, "image_sigma_px");
  if (!sigma) return sigma.error();
  if (*sigma) {
    if (!(**sigma > 0 && **sigma <= 10)) {
      return BadParams("image_sigma_px must be a number of pixels above 0, at most 10");
    }
    plan->image_sigma_px = **sigma;
  }
  return {};
}

// Where the approach goes below a view (config.h): 0 for straight moves.
double ApproachDeg(const SequenceConfig& config, bool planned) {
  return config.approach.value_or(planned) ? config.approach_deg : 0.0;
}

Result<std::optional<long>> OptSteps(const json& params, const char* key) {
  if (!params.contains(key)) return std::optional<long>();
  const json& v = params[key];
  if (!v.is_number_integer()) {
    return BadParams(std::string(key) + " must be an integer number of steps, got " + v.dump());
  }
  if (v.get<double>() > 1e9 || v.get<double>() < -1e9) {
    return BadParams(std::string(key) + " " + v.dump() +
                     " is out of range (-1000000000 to 1000000000 steps)");
  }
  return std::optional<long>(v.get<long>());
}

Result<bool> OptBool(const json& params, const char* key, bool fallback) {
  if (!params.contains(key)) return fallback;
  if (!params[key].is_boolean()) {
    return BadParams(std::string(key) + " must be true or false, got " + params[key].dump());
  }
  return params[key].get<bool>();
}

// A list of `n` finite numbers, each within +-`bound`, at params[key].
Result<Eigen::VectorXd> Numbers(const json& params, const char* key, size_t n, double bound,
                                const char* what) {
  const json& v = params[key];
  bool ok = v.is_array() && v.size() == n;
  Eigen::VectorXd out(static_cast<Eigen::Index>(n));
  for (size_t i = 0; ok && i < n; ++i) {
    ok = v[i].is_number() && std::isfinite(v[i].get<double>()) &&
         std::abs(v[i].get<double>()) <= bound;
    if (ok) out(static_cast<Eigen::Index>(i)) = v[i].get<double>();
  }
  if (!ok) return BadParams(std::string(key) + " must be " + what + ", got " + v.dump());
  return out;
}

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
  halter_ = std::thread([this] { HalterLoop(); });
}

Service::~Service() {
  head_->OnPosition(nullptr);
  worker_.Join();
  planning_.Join();
  {
    std::lock_guard lock(halt_mu_);
    halt_quit_ = true;
  }
  halt_cv_.notify_all();
  if (halter_.joinable()) halter_.join();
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

void Service::Halt(std::function<void(const Status&)> halted) {
  {
    std::lock_guard lock(halt_mu_);
    halt_waiters_.push_back(std::move(halted));
  }
  halt_cv_.notify_one();
}

void Service::HalterLoop() {
  std::unique_lock lock(halt_mu_);
  for (;;) {
    halt_cv_.wait(lock, [&] { return halt_quit_ || !halt_waiters_.empty(); });
    if (halt_waiters_.empty()) return;  // quit, with no halt owed
    auto waiters = std::move(halt_waiters_);
    halt_waiters_.clear();
    lock.unlock();
    const Status halted = head_->Stop();
    for (auto& waiter : waiters) {
      asio::post(io_, [waiter = std::move(waiter), halted] { waiter(halted); });
    }
    lock.lock();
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

void Service::Calibrate(const json& params, const std::shared_ptr<Client>&, Done done) {
  if (Status s = OnlyKnown(params, {"motions", "method", "model", "kinematics", "settle_ms",
                                    "frames_per_view", "views", "max_seconds", "objective"});
      !s) {
    return done(s.error());
  }
  SequenceSpec spec(config_.sequence);
  std::string method(calib::ToString(config_.sequence.method));
  std::string model(calib::ToString(config_.sequence.model));
  std::string kinematics(calib::ToString(config_.calibration.kinematics));
  const bool planned = params.contains("motions") && params["motions"] == "planned";
  if (params.contains("motions") && !planned) {
    if (params["motions"].is_string()) {
      return done(BadParams("motions must be a list of motions or \"planned\", got " +
                            params["motions"].dump()));
    }
    auto m = MotionsFromJson(params["motions"], "motions");
    if (!m) return done(BadParams(m.error().message));
    spec.motions = *m;
  }
  for (const char* key : {"views", "max_seconds", "objective"}) {
    if (!planned && params.contains(key)) {
      return done(BadParams(std::string(key) + " goes with \"motions\": \"planned\""));
    }
  }
  for (auto [key, out] : {std::pair{"method", &method}, std::pair{"model", &model},
                          std::pair{"kinematics", &kinematics}}) {
    if (!params.contains(key)) continue;
    if (!params[key].is_string()) return done(BadParams(std::string(key) + " must be a string"));
    *out = params[key].get<std::string>();
  }
  if (Status s = IntegerIn(params, "settle_ms", 0, 60000, &spec.settle_ms); !s) {
    return done(s.error());
  }
  if (Status s =
          IntegerIn(params, "frames_per_view", 1, calib::kMaxFramesPerView, &spec.frames_per_view);
      !s) {
    return done(s.error());
  }
  auto m = calib::ParseMethod(method);
  if (!m)
    return done(BadParams("method must be " + calib::MethodNames() + ", got \"" + method + "\""));
  auto cm = calib::ParseCameraModel(model);
  if (!cm) {
    return done(
        BadParams("model must be one of " + calib::CameraModelNames() + ", got \"" + model + "\""));
  }
  auto km = calib::ParseKinematicsModel(kinematics);
  if (!km) {
    return done(BadParams("kinematics must be " + calib::KinematicsModelNames() + ", got \"" +
                          kinematics + "\""));
  }
  spec.solve.method = *m;
  spec.solve.model = *cm;
  spec.solve.kinematics = *km;
  spec.approach_deg = ApproachDeg(config_.sequence, planned);

  if (planned) {
    PlanSpec plan = PlanFor(spec);
    if (Status s = ReadPlanParams(params, &plan); !s) return done(s.error());
    const bool estimate = CurrentCalibration("").ok();
    const int stages = (estimate ? 0 : SequenceStages(3)) + 1 + SequenceStages(plan.views);
    StartJob(
        "calibrate", stages,
        "calibration on " + std::to_string(plan.views) + " planned views (objective " +
            std::string(calib::ToString(plan.objective)) + "), method " + method + ", model " +
            model + ", kinematics " + kinematics,
        [this, spec, plan](const Lease& lease, const Job& job,
                           const Sequencer::OnProgress& progress) -> Result<json> {
          return PlannedWork(lease, job, progress, plan, spec);
        },
        std::move(done));
    return;
  }
  const std::string description = "calibration with " + std::to_string(spec.motions.size()) +
                                  " motions, method " + method + ", model " + model +
                                  ", kinematics " + kinematics;
  StartJob(
      "calibrate", SequenceStages(static_cast<int>(spec.motions.size()) + 1), description,
      [this, spec](const Lease& lease, const Job& job,
                   const Sequencer::OnProgress& progress) -> Result<json> {
        Sequencer sequencer(*head_, store_, config_.chart);
        auto result = sequencer.Run(lease, spec, progress, job.cancel, job.stay);
        if (!result) return result.error();
        return Adopt(*result, job);
      },
      std::move(done));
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
  return doc;
}

PlanSpec Service::PlanFor(const SequenceSpec& spec) const {
  PlanSpec plan;
  plan.solve = spec.solve;
  plan.settle_s = 1e-3 * spec.settle_ms;
  plan.vision_settle = spec.settle.vision;
  plan.frames = spec.frames_per_view;
  plan.approach_deg = ApproachDeg(config_.sequence, true);
  return plan;
}

Result<Service::Planned> Service::PlanNow(const calib::CalibrationFile& estimate,
                                          const drivers::Steps& start, PlanSpec plan,
                                          const Lease* lease) {
  using Clock = std::chrono::steady_clock;
  auto since = [](Clock::time_point t) {
    return std::chrono::duration<double>(Clock::now() - t).count();
  };
  const auto t0 = Clock::now();
  if (plan.ChoosesFrames()) {
    if (lease) {
      auto fresh = FreshNoisePx(*lease);
      if (!fresh) return fresh.error().With("measuring the image noise to plan frames");
    }
    if (const double fresh = fresh_sigma_px_; fresh > 0) plan.fresh_sigma_px = fresh;
  }
  std::atomic<double>& planning_s = planning_s_[plan.fresh_sigma_px ? 1 : 0];
  plan.finish_s_per_view = finish_s_per_view_;
  if (const double seen_ms = vision_settle_ms_; plan.vision_settle && seen_ms > 0) {
    // As long as the last run's vision settle took, to its settled frame's
    // exposure: that frame comes as a fixed settle's first frame does, but
    // for the half period a fixed settle waits on average for an exposure
    // to begin (Head::FrameWaitS).
    const double half_period_s = 0.5 * head_->FramePeriodS().value_or(0);
    plan.settle_s = std::max(0.0, 1e-3 * seen_ms - half_period_s);
  }
  // The bound is the whole planned calibration's, its planning too: as
  // long as the last one took.
  double planning = planning_s;
  const std::optional<double> asked = plan.max_seconds;
  if (asked) plan.max_seconds = *asked - planning;
  std::optional<calib::PlanCandidates> candidates;
  auto planned = PlanOnHead(*head_, config_.chart, estimate, start, plan, &candidates);
  planning_s = since(t0);
  if (asked && planning <= 0 && planned && planned->planned.seconds &&
      *planned->planned.seconds + planning_s > *asked) {
    // The first plan of its kind (frames a view given or chosen) since the
    // daemon started did not know how long planning takes, and does not
    // fit with it: again, from the same candidates, leaving time for that
    // plan and this one (its choosing alone, and half as long again: plans
    // vary). planning_s stays the first plan's, as long as a plan takes
    // that finds its candidates.
    planning = planning_s + 1.5 * planned->choosing_s;
    plan.max_seconds = *asked - planning;
    planned = PlanOnHead(*head_, config_.chart, estimate, start, plan, &candidates);
  }
  if (!planned) {
    if (!asked || planning <= 0) return planned.error();
    char text[96];
    std::snprintf(text, sizeof text, " (the %g s asked for, less the %.2f s planning takes)",
                  *asked, planning);
    return MakeError(planned.error().code, planned.error().message + text);
  }
  Planned out{*planned, ToJson(*planned, plan.solve.kinematics)};
  out.json["planning_seconds"] = since(t0);
  return out;
}

namespace {
// Frames FreshNoisePx measures on: 4 tell the noise to some 4%, 2 to 7%.
constexpr int kFreshNoiseFrames = 4;
}  // namespace

Result<double> Service::FreshNoisePx(const Lease& lease) {
  if (const double known = fresh_sigma_px_; known > 0) return known;
  const calib::Chart& chart = config_.chart;
  if (chart.type != calib::Chart::Type::kChessboard) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "the image noise is measured on a chessboard, and the config's chart is a "
                     "points chart: give frames_per_view");
  }
  // Still: a settle after the last move, as a run waits.
  std::int64_t after =
      std::max(drivers::MonotonicNowNs(),
               head_->LastMotionEndNs() + std::int64_t{1000000} * config_.sequence.settle_ms);
  std::vector<std::vector<Eigen::Vector2d>> corners;
  const auto timeout = std::chrono::milliseconds(config_.sequence.frame_timeout_ms);
  for (int k = 0; k < kFreshNoiseFrames; ++k) {
    auto frame = head_->FrameAfter(lease, after, timeout);
    if (!frame) return frame.error();
    after = frame->exposure_start_ns + 1;
    auto found = calib::FollowChessboard(frame->image, corners.empty() ? nullptr : &corners[0],
                                         chart.cols, chart.rows);
    if (!found) {
      return found.error().With("frame " + std::to_string(k + 1) + " of " +
                                std::to_string(kFreshNoiseFrames));
    }
    corners.push_back(std::move(*found));
  }
  auto fresh = calib::FreshNoisePx(corners);
  if (!fresh) return fresh.error();
  spdlog::info("the image noise fresh in every frame: {:.4f} px", *fresh);
  fresh_sigma_px_ = *fresh;
  return *fresh;
}

Result<json> Service::PlannedWork(const Lease& lease, const Job& job,
                                  const Sequencer::OnProgress& progress, const PlanSpec& plan,
                                  const std::optional<SequenceSpec>& run) {
  Sequencer sequencer(*head_, store_, config_.chart);
  auto estimate = CurrentCalibration("");
  const bool first = !estimate;
  const int paper_views = static_cast<int>(SequenceConfig().motions.size()) + 1;
  const int before = first ? SequenceStages(paper_views) : 0;
  int total = before + 1 + (run ? SequenceStages(plan.views) : 0);
  json estimate_json = {{"paper_sequence_run", first}};
  if (first) {
    // No estimate to plan from: the paper's sequence gives one (and the
    // current calibration, should the planned run fail).
    SequenceSpec paper = run.value_or(SequenceSpec(config_.sequence));
    paper.motions = SequenceConfig().motions;
    paper.solve = plan.solve;
    paper.solve.method = calib::Method::kLm;
    paper.approach_deg = 0;
    paper.min_margin_px = 0;
    auto result = sequencer.Run(
        lease, paper,
        [&](const Progress& p) {
          progress({p.stage, total, "estimating: " + p.what});
        },
        job.cancel, job.stay);
    if (!result) return result.error().With("running the paper's sequence for an estimate");
    const json adopted = Adopt(*result, job);
    estimate_json["job"] = job.id;
    estimate_json["session_path"] = adopted["session_path"];
    estimate_json["note"] =
        "there was no calibration: the paper's sequence ran first for an estimate to plan from, "
        "and is the current calibration now";
    estimate = result->calibration;
  }
  progress({before + 1, total, "planning " + std::to_string(plan.views) + " views"});
  if (job.cancel) return Cancelled("planning");
  auto start = head_->Position(lease);
  if (!start) return start.error().With("reading the start position");
  auto planning = PlanNow(*estimate, *start, plan, &lease);
  if (!planning) return planning.error();
  const PlanOutcome& planned = planning->outcome;
  json& plan_json = planning->json;
  estimate_json["calibration"] = estimate->created;
  plan_json["estimate"] = estimate_json;
  if (!run) return plan_json;

  SequenceSpec spec = *run;
  spec.motions = planned.planned.motions;
  spec.frames_per_view = planned.planned.frames_per_view;
  spec.predicted = planned.planned.stddev;
  // The plan keeps the chart's outline a margin inside the image, and more
  // where the estimate is less sure; the captured image must show at least
  // half of the least margin.
  spec.min_margin_px = 0.5 * calib::ViewConstraints().margin *
                       std::min(estimate->image_size.width, estimate->image_size.height);
  const int views = static_cast<int>(spec.motions.size()) + 1;
  total = before + 1 + SequenceStages(views);
  auto result = sequencer.Run(
      lease, spec,
      [&](const Progress& p) {
        progress({before + 1 + p.stage, total, p.what});
      },
      job.cancel, job.stay);
  if (!result) return result.error();
  json doc = Adopt(*result, job);  // with predicted_stddev
  // The calibration's time from the planning on, as max_seconds bounds it.
  doc["seconds"] = plan_json["planning_seconds"].get<double>() + result->seconds;
  doc["predicted_seconds"] = plan_json["predicted_seconds"];
  doc["plan"] = plan_json;
  return doc;
}

void Service::CalibrationPlan(const json& params, const std::shared_ptr<Client>&, Done done) {
  if (Status s = OnlyKnown(
          params, {"views", "max_seconds", "objective", "image_sigma_px", "frames_per_view"});
      !s) {
    return done(s.error());
  }
  SequenceSpec spec(config_.sequence);
  spec.solve.model = config_.sequence.model;
  spec.solve.kinematics = config_.calibration.kinematics;
  if (Status s =
          IntegerIn(params, "frames_per_view", 1, calib::kMaxFramesPerView, &spec.frames_per_view);
      !s) {
    return done(s.error());
  }
  PlanSpec plan = PlanFor(spec);
  if (Status s = ReadPlanParams(params, &plan); !s) return done(s.error());
  auto estimate = CurrentCalibration("");
  if (!estimate) {
    // The answer waits for the paper's sequence, run as a job.
    StartJob(
        "calibrate", SequenceStages(3) + 1, "the paper's sequence, for calibration.plan's estimate",
        [this, plan](const Lease& lease, const Job& job, const Sequencer::OnProgress& progress)
            -> Result<json> { return PlannedWork(lease, job, progress, plan, std::nullopt); },
        std::move(done), true);
    return;
  }
  // Nothing moves. The frame period is measured on two frames when no
  // frame has told it yet, and the fresh noise when the plan chooses its
  // frames and it is not known yet, where the head is free.
  std::shared_ptr<Lease> lease;
  if (!head_->FramePeriodS() || (plan.ChoosesFrames() && fresh_sigma_px_ == 0)) {
    if (auto l = head_->Acquire({Activity::kCapture, 0}))
      lease = std::make_shared<Lease>(std::move(*l));
  }
  // Without the head (a job holds it) nothing waits for the hardware: the
  // plan is made at once, beside the job, from what is known.
  On(
      lease ? worker_ : planning_,
      [this, plan, lease, estimate = std::move(*estimate)]() -> Result<json> {
        for (int k = 0; lease && !head_->FramePeriodS() && k < 2; ++k) {
          if (!head_->FrameAfter(*lease, drivers::MonotonicNowNs(), std::chrono::seconds(2))) break;
        }
        auto planned = PlanNow(estimate, head_->State().steps, plan, lease.get());
        if (!planned) return planned.error();
        planned->json["estimate"] = {{"paper_sequence_run", false},
                                     {"calibration", estimate.created}};
        return planned->json;
      },
      std::move(done));
}

void Service::Verify(const json& params, const std::shared_ptr<Client>&, Done done) {
  if (Status s = OnlyKnown(params, {"views", "settle_ms", "tolerance"}); !s) return done(s.error());
  VerifySpec spec(config_.sequence);
  // A session has at least 3 views (files.md): the verify's is one too.
  if (Status s = IntegerIn(params, "views", calib::kMinVerifyViews, 32, &spec.views); !s) {
    return done(s.error());
  }
  if (Status s = IntegerIn(params, "settle_ms", 0, 60000, &spec.settle_ms); !s) {
    return done(s.error());
  }
  spec.approach_deg = ApproachDeg(config_.sequence, true);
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
  auto calibration = CurrentCalibration("to verify");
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
  // On disk before anyone hears the number, so that a kill -9 right after
  // the reply never lets it name a second job: reserved a block at a time,
  // one write (and its fsync) every kJobsReserved jobs on the IO thread.
  if (job->id > job_reserved_) {
    if (Status saved = store_.SaveLastJob(job->id + kJobsReserved - 1); saved) {
      job_reserved_ = job->id + kJobsReserved - 1;
    } else {
      spdlog::warn("job {}: its number may be given again after a restart: {}", job->id,
                   saved.error().message);
    }
  }
  {
    std::lock_guard lock(jobs_mu_);
    ++next_job_;
    job->created = pthead::NowIso8601();
    job->stages = stages;
    job->what = "queued";
    jobs_[job->id] = job;
    while (jobs_.size() > kJobsKept) jobs_.erase(jobs_.begin());
    current_job_ = job;
  }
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
        {
          std::lock_guard lock(jobs_mu_);
          if (result) {
            job->state = JobState::kDone;
            job->what = "done";
            job->result = std::move(*result);
          } else {
            job->state = result.error().code == ErrorCode::kCancelled ? JobState::kCancelled
                                                                      : JobState::kFailed;
            job->error = ToRpcError(result.error());
          }
          if (current_job_ == job) current_job_.reset();
        }
        if (!result) spdlog::warn("job {}: {}", job->id, result.error().message);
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
  if (params.contains("pixel") == params.contains("world")) {
    return done(BadParams(
        "give either pixel [u, v] (seen from where the head is) or world [x, y, z] (metres, in "
        "the calibration's world frame)"));
  }
  calib::Target target;
  if (params.contains("pixel")) {
    auto pixel = Numbers(params, "pixel", 2, 1e6, "[u, v], two finite numbers of pixels");
    if (!pixel) return done(pixel.error());
    target.pixel = Eigen::Vector2d((*pixel)(0), (*pixel)(1));
    auto depth = OptNumber(params, "depth_m");
    if (!depth) return done(depth.error());
    if (*depth && !(**depth > 0 && **depth <= kMaxDepthM)) {
      return done(BadParams(
          "depth_m must be a distance along the optical axis of more than 0 and at most " +
          std::to_string(static_cast<int>(kMaxDepthM)) + " m (1000 km); got " +
          params["depth_m"].dump()));
    }
    target.depth_m = *depth;
  } else {
    if (params.contains("depth_m")) return done(BadParams("depth_m goes with pixel, not world"));
    auto world = Numbers(params, "world", 3, 1e6, "[x, y, z], three finite numbers of metres");
    if (!world) return done(world.error());
    target.world = Eigen::Vector3d((*world)(0), (*world)(1), (*world)(2));
  }
  auto calibration = CurrentCalibration("to point with");
  if (!calibration) return done(calibration.error());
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
      [this, shared, target,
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
            {"target_base_m", {point->x(), point->y(), point->z()}}};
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
