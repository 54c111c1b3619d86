// Threads inside the daemon: their priority, and the one shape of a thread
// that runs queued tasks in order.
#pragma once

#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>

namespace pthead::daemon {

// Makes the calling thread yield to the IO thread (nice 10): hardware work
// and number crunching must not slow `status` down. Refused under systemd's
// SystemCallFilter (EPERM), which is harmless.
void LowerThisThreadsPriority();

// One thread running the tasks posted to it, one at a time and in order, at
// the lowered priority (LowerThisThreadsPriority) or, for what must never
// wait behind number crunching (the halter, which stops the motors), at the
// daemon's own. Threads: Post from any thread; Join (and the destructor)
// from the thread that made it, which waits for the tasks already queued to
// run.
class WorkerThread {
 public:
  enum class Priority { kLowered, kNormal };
  explicit WorkerThread(Priority priority = Priority::kLowered);
  ~WorkerThread() { Join(); }
  WorkerThread(const WorkerThread&) = delete;
  WorkerThread& operator=(const WorkerThread&) = delete;

  void Post(std::function<void()> task);
  // Runs what is queued, then ends the thread; Post after it is a bug.
  void Join();

 private:
  void Loop(Priority priority);

  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> tasks_;  // under mu_
  bool quit_ = false;                        // under mu_
  std::thread thread_;
};

}  // namespace pthead::daemon
