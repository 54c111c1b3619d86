#include "pthead/daemon/threads.h"

#include <sys/resource.h>
#include <unistd.h>

namespace pthead::daemon {

void LowerThisThreadsPriority() {
  (void)::setpriority(PRIO_PROCESS, static_cast<id_t>(::gettid()), 10);
}

WorkerThread::WorkerThread(Priority priority) : thread_([this, priority] { Loop(priority); }) {}

void WorkerThread::Post(std::function<void()> task) {
  {
    std::lock_guard lock(mu_);
    tasks_.push_back(std::move(task));
  }
  cv_.notify_one();
}

void WorkerThread::Join() {
  {
    std::lock_guard lock(mu_);
    quit_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void WorkerThread::Loop(Priority priority) {
  if (priority == Priority::kLowered) LowerThisThreadsPriority();
  std::unique_lock lock(mu_);
  for (;;) {
    cv_.wait(lock, [&] { return quit_ || !tasks_.empty(); });
    if (tasks_.empty()) return;  // quit, with nothing left to do
    auto task = std::move(tasks_.front());
    tasks_.pop_front();
    lock.unlock();
    task();
    lock.lock();
  }
}

}  // namespace pthead::daemon
