#pragma once
// A fixed set of worker threads that run one indexed job at a time:
// run(n, fn) calls fn(i) for i in [0, n) and returns when all are done.
// Workers claim tasks one at a time from a shared counter, so a slow task
// (an environment that resets) does not leave the other thread idle;
// callers give each task its own data, so results never depend on which
// thread ran a task or on timing.
//
// A rollout calls run() once per environment step, a few hundred
// microseconds of work; waking a sleeping thread through the kernel costs
// tens of microseconds on a virtual machine. So both sides spin for a short
// while (kSpin) before they sleep: back-to-back jobs never touch the kernel,
// and an idle pool still sleeps.

#include <atomic>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace posa {

class ThreadPool {
 public:
  // `num_threads` counts the calling thread, which works too: 1 means no
  // extra threads.
  explicit ThreadPool(int num_threads);
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  [[nodiscard]] int num_threads() const { return static_cast<int>(workers_.size()) + 1; }

  // Runs fn(0..n-1) on all threads. Allocation-free.
  // An exception thrown by a task is rethrown here (the first one).
  void run(int n, const std::function<void(int)>& fn);

 private:
  void work(int worker);
  void run_share();

  std::vector<std::thread> workers_;
  std::mutex mutex_;
  std::condition_variable start_, done_;
  const std::function<void(int)>* job_ = nullptr;
  int tasks_ = 0;
  std::atomic<int> next_{0};
  std::atomic<int> pending_{0};
  std::atomic<long> generation_{0};
  std::atomic<bool> stop_{false};
  std::exception_ptr error_;
};

}  // namespace posa
