// The daemon's methods (docs/protocol.md), independent of the transport:
// a line in from a client, reply lines and events out through it.
//
// Threads: everything here runs on the IO thread (the asio io_context),
// which never waits for the hardware. The hardware work (move, home,
// capture, calibrate) runs on one worker thread, a plan made while a job
// holds the head on a planning thread, and halts (stop, Shutdown) on a
// halter thread of their own, so that a stop never queues behind the
// worker; each posts its replies back.
#pragma once

#include <sys/types.h>

#include <asio/io_context.hpp>
#include <asio/steady_timer.hpp>
#include <atomic>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "pthead/calib/files.h"
#include "pthead/daemon/config.h"
#include "pthead/daemon/head.h"
#include "pthead/daemon/planner.h"
#include "pthead/daemon/sequencer.h"
#include "pthead/daemon/store.h"
#include "pthead/daemon/threads.h"
#include "pthead/protocol/jsonrpc.h"

namespace pthead::daemon {

// One connection as the service sees it.
class Client {
 public:
  virtual ~Client() = default;
  // Queues a line (without its newline) for the peer. IO thread only.
  virtual void Send(std::string line) = 0;
  std::set<std::string> topics;  // subscribed event topics
  pid_t pid = 0;
  uid_t uid = 0;
  gid_t gid = 0;
  bool read_only = false;  // in server.readonly_group: may only read
};

// Threads: HandleLine, Connected, Disconnected, Publish, Shutdown and
// Summary on the IO thread; the constructor and destructor on main (the
// destructor joins the worker and the halter); head() on main at start-up.
class Service {
 public:
  Service(asio::io_context& io, Config config, std::unique_ptr<Head> head, Store store);
  ~Service();
  Service(const Service&) = delete;
  Service& operator=(const Service&) = delete;

  // Handles one request line; replies now or later through `client`.
  void HandleLine(const std::shared_ptr<Client>& client, std::string_view line);
  // A client connected or went away (for subscriptions and counts).
  void Connected(const std::shared_ptr<Client>& client);
  void Disconnected(const Client* client);
  // Sends an event to every client subscribed to its topic. IO thread only.
  void Publish(const std::string& topic, nlohmann::json event);
  // Stops the motors and cancels the job (which then stays where it
  // halted); returns at once. The destructor waits for the worker. IO thread.
  void Shutdown();
  // One line for systemd's STATUS=.
  [[nodiscard]] std::string Summary() const;
  [[nodiscard]] Head& head() { return *head_; }

 private:
  enum class JobState { kQueued, kRunning, kDone, kFailed, kCancelled };
  static const char* ToString(JobState state);
  struct Job {
    int id = 0;
    std::string kind;  // "calibrate" or "verify"
    JobState state = JobState::kQueued;
    std::string created;
    int stage = 0, stages = 0;  // Progress's; the protocol's "step"
    std::string what;
    nlohmann::json result;  // on done
    std::optional<protocol::RpcError> error;
    std::atomic<bool> cancel{false};
    std::atomic<bool> stay{false};  // stopped: do not return to the start
  };
  using Done = std::function<void(Result<nlohmann::json>)>;
  using Handler = void (Service::*)(const nlohmann::json& params, const std::shared_ptr<Client>&,
                                    Done done);

  void GetStatus(const nlohmann::json& params, const std::shared_ptr<Client>&, Done done);
  void Move(const nlohmann::json& params, const std::shared_ptr<Client>&, Done done);
  void Stop(const nlohmann::json& params, const std::shared_ptr<Client>&, Done done);
  void Home(const nlohmann::json& params, const std::shared_ptr<Client>&, Done done);
  void Capture(const nlohmann::json& params, const std::shared_ptr<Client>&, Done done);
  void Calibrate(const nlohmann::json& params, const std::shared_ptr<Client>&, Done done);
  // calibrate's sequence from its params and the config.
  Result<SequenceSpec> CalibrateSpec(const nlohmann::json& params, bool planned) const;
  // calibrate {"target": "scene"} (service_scene.cc), and its spec.
  void CalibrateScene(const nlohmann::json& params, Done done);
  Result<SceneSpec> SceneCalibrateSpec(const nlohmann::json& params) const;
  void Verify(const nlohmann::json& params, const std::shared_ptr<Client>&, Done done);
  // verify {"target": "scene"} (service_scene.cc), and the session folder of
  // the newest scene reference of the calibration created at `created`:
  // empty when it has none.
  void VerifyScene(const nlohmann::json& params, Done done);
  std::filesystem::path SceneReference(const std::string& created) const;
  void JobGet(const nlohmann::json& params, const std::shared_ptr<Client>&, Done done);
  void JobCancel(const nlohmann::json& params, const std::shared_ptr<Client>&, Done done);
  void Point(const nlohmann::json& params, const std::shared_ptr<Client>&, Done done);
  void CalibrationGet(const nlohmann::json& params, const std::shared_ptr<Client>&, Done done);
  void CalibrationExport(const nlohmann::json& params, const std::shared_ptr<Client>&, Done done);
  void CalibrationReport(const nlohmann::json& params, const std::shared_ptr<Client>&, Done done);
  void CalibrationPlan(const nlohmann::json& params, const std::shared_ptr<Client>&, Done done);
  // service_history.cc: the calibrations kept in their sessions.
  void CalibrationList(const nlohmann::json& params, const std::shared_ptr<Client>&, Done done);
  void CalibrationUse(const nlohmann::json& params, const std::shared_ptr<Client>&, Done done);
  void CalibrationCompare(const nlohmann::json& params, const std::shared_ptr<Client>&, Done done);
  void CalibrationHistory(const nlohmann::json& params, const std::shared_ptr<Client>&, Done done);
  void Subscribe(const nlohmann::json& params, const std::shared_ptr<Client>&, Done done);

  struct StopWait {
    asio::steady_timer timer;      // polls until the head is free
    asio::steady_timer halt_wait;  // gives up on a halt that does not go through
    std::chrono::steady_clock::time_point deadline;
    Done done;  // null once answered
  };
  void ReplyWhenFree(const std::shared_ptr<StopWait>& wait);
  // A job's work, on the worker thread with the head held: its result, or
  // why it failed (kCancelled: cancelled).
  using JobWork =
      std::function<Result<nlohmann::json>(const Lease&, const Job&, const Sequencer::OnProgress&)>;
  // Takes the head for a job (kBusy, answered now, when it is held), numbers
  // and keeps it, answers {job, kind, state} (or, `reply_at_end`, the job's
  // result or error once it is over), runs `work` on the worker and
  // publishes each step and the end on the "job" topic.
  void StartJob(const std::string& kind, int stages, const std::string& description, JobWork work,
                Done done, bool reply_at_end = false);
  // StartJob's steps: job numbers up to `id` on disk (IO thread); a job's
  // entry in the registry, queued and current; its outcome recorded (the
  // worker).
  void ReserveJobNumbers(int id);
  void RegisterJob(const std::shared_ptr<Job>& job, int stages);
  void RecordOutcome(const std::shared_ptr<Job>& job, Result<nlohmann::json>* result);
  // A finished run's calibration made current: its document, with the
  // session's and report's paths and the seconds.
  nlohmann::json Adopt(const SequenceResult& result, const Job& job);
  // The verdict's options: the config's, over the unit's range (Head::Limits).
  [[nodiscard]] calib::QualityOptions QualityOptions() const;
  // A plan's settings for runs like `spec` (its settle, frames and solve).
  PlanSpec PlanFor(const SequenceSpec& spec) const;
  // Plans from `estimate` at `start` (PlanOnHead), with the time the daemon
  // last took to plan and to finish a run counted in max_seconds; the plan
  // and calibration.plan's answer, with planning_seconds.
  struct Planned {
    PlanOutcome outcome;
    nlohmann::json json;
  };
  // A plan that chooses its frames a view measures the fresh noise first
  // (FreshNoisePx) with `lease`, counted in its planning; without a lease,
  // and no measurement kept, its frames are the spec's.
  Result<Planned> PlanNow(const calib::CalibrationFile& estimate, const drivers::Steps& start,
                          PlanSpec plan, const Lease* lease);
  // The image noise fresh in every frame (calib::FreshNoisePx), for a plan
  // that chooses its frames a view: measured once, on four frames of the
  // chart where the head is (exposed a settle after its last move), then
  // kept as long as the daemon runs.
  Result<double> FreshNoisePx(const Lease& lease);
  // A planned run's work (calibrate {"motions": "planned"}, and
  // calibration.plan without a calibration): the estimate (the current
  // calibration, or the paper's sequence run first), the plan, then with
  // `run` the planned views.
  Result<nlohmann::json> PlannedWork(const Lease& lease, const Job& job,
                                     const Sequencer::OnProgress& progress, const PlanSpec& plan,
                                     const std::optional<SequenceSpec>& run);
  // Halts the head on the halter thread, then `halted` with the outcome on
  // the IO thread. Halts asked for while one is under way share the next.
  void Halt(std::function<void(const Status&)> halted);
  void RunHalt();  // the halter thread: one Stop for the halts waiting
  // Runs `work` on `thread` (the worker, unless said), then `done` with its
  // result on the IO thread.
  void OnWorker(std::function<Result<nlohmann::json>()> work, Done done);
  void On(WorkerThread& thread, std::function<Result<nlohmann::json>()> work, Done done);
  nlohmann::json JobJson(const Job& job) const;  // under jobs_mu_
  // The current calibration, parsed; kNotFound naming `purpose` without one.
  Result<calib::CalibrationFile> CurrentCalibration(const std::string& purpose) const;
  // The same, kNotFound too when the current one is a scene's (no world
  // frame): for what needs the chart's (verify, planning, a world point).
  Result<calib::CalibrationFile> CurrentChartCalibration(const std::string& purpose) const;
  // calibration.list's answer, and the calibration params[key] names (a
  // kept session, or "current", the default).
  nlohmann::json KeptList() const;
  Result<calib::CalibrationFile> Named(const nlohmann::json& params, const char* key,
                                       const std::string& purpose = "to compare") const;
  nlohmann::json PositionJson(const HeadState& state) const;
  Result<std::shared_ptr<Job>> FindJob(const nlohmann::json& params);

  asio::io_context& io_;
  const Config config_;
  std::unique_ptr<Head> head_;
  const Store store_;
  // Each method's handler, and whether a member of server.readonly_group
  // may call it (it changes nothing and moves nothing).
  struct Method {
    Handler handler;
    bool read_only;
  };
  const std::map<std::string, Method> methods_;
  // The names of the methods `which` picks, in order, comma-separated.
  std::string MethodNames(const std::function<bool(const Method&)>& which) const;
  std::vector<std::weak_ptr<Client>> clients_;  // IO thread only

  // The current calibration, as calibration.json holds it (null: none).
  mutable std::mutex calibration_mu_;
  nlohmann::json calibration_;
  // A calibration.json found unreadable at start-up: where it was moved and why.
  std::string calibration_set_aside_;
  // The last calibration's work after its last frame, seconds a view
  // (PlanSpec), and how long the last plan took that found its candidates,
  // of those with their frames a view given ([0]) and chosen ([1]).
  std::atomic<double> finish_s_per_view_{0};
  std::atomic<double> planning_s_[2] = {0, 0};
  // The last run's vision settle (SequenceResult), ms; 0: none yet.
  std::atomic<double> vision_settle_ms_{0};
  std::atomic<double> fresh_sigma_px_{0};  // FreshNoisePx; 0: not measured yet
  // The last plan calibration.plan answered, for the planned calibration
  // that follows it from the same estimate, start and settings to run the
  // plan the client was shown (not plan again, with a budget that moved by
  // the time planning takes). Taken once, within kAnsweredPlanS.
  struct AnsweredPlan {
    std::string key;  // PlanKey
    int views = 0;    // asked for; the plan's own count matches too
    std::chrono::steady_clock::time_point at;
    Planned planned;
  };
  static constexpr double kAnsweredPlanS = 120;
  std::mutex answered_mu_;
  std::optional<AnsweredPlan> answered_;  // under answered_mu_
  static std::string PlanKey(const calib::CalibrationFile& estimate, const drivers::Steps& start,
                             const PlanSpec& plan);
  void KeepAnswered(const calib::CalibrationFile& estimate, const drivers::Steps& start,
                    const PlanSpec& plan, const Planned& planned);
  std::optional<Planned> TakeAnswered(const calib::CalibrationFile& estimate,
                                      const drivers::Steps& start, const PlanSpec& plan);

  mutable std::mutex jobs_mu_;
  std::map<int, std::shared_ptr<Job>> jobs_;  // the last few
  int next_job_ = 1;
  // The highest number on disk (Store::LastJob); numbers up to it may be
  // given without a write. IO thread only.
  int job_reserved_ = 0;
  static constexpr int kJobsReserved = 16;
  std::shared_ptr<Job> current_job_;

  // The hardware work (jobs, capture), and planning that needs no hardware
  // (a plan asked for while a job holds the head), which must not wait for it.
  WorkerThread worker_, planning_;

  // The halter: a Stop for every Halt asked for since the last began, at
  // the daemon's priority (RunHalt).
  std::mutex halt_mu_;
  std::vector<std::function<void(const Status&)>> halt_waiters_;  // under halt_mu_
  WorkerThread halter_{WorkerThread::Priority::kNormal};
};

// The JSON-RPC error for an Error: its code, its message, and in `data` the
// pthead error name ({"error": "limit"}).
protocol::RpcError ToRpcError(const Error& error);

}  // namespace pthead::daemon
