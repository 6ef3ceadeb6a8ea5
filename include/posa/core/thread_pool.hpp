#pragma once
// A fixed set of worker threads that run one indexed job at a time:
// run(n, fn) calls fn(i) for i in [0, n) and returns when all are done.
// Workers claim tasks one at a time, so a slow task (an environment that
// resets) does not leave the other thread idle; callers give each task its
// own data, so results never depend on which thread ran a task or on
// timing. With two threads the caller claims from the front and the worker
// from the back: task i then stays on the same core from one call to the
// next unless the balance needs it elsewhere, and its data (an
// environment's simulator state) stays in that core's cache.
//
// A rollout calls run() once per environment step, a few hundred
// microseconds of work; waking a sleeping thread through the kernel costs
// tens of microseconds on a virtual machine. So both sides spin for a short
// while (kSpin) before they sleep: back-to-back jobs never touch the kernel,
// and an idle pool still sleeps.

#include <atomic>
#include <condition_variable>
#include <cstdint>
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
  void run_share(int worker);
  // Claims the next task for `worker` (two threads: caller front, worker
  // back); -1 when none is left.
  int claim(int worker);

  std::vector<std::thread> workers_;
  std::mutex mutex_;
  std::condition_variable start_, done_;
  const std::function<void(int)>* job_ = nullptr;
  int tasks_ = 0;
  std::atomic<int> next_{0};
  // Two threads: the front and back ends of the unclaimed range, packed
  // into one word so that a claim is a single compare-and-swap.
  std::atomic<std::uint64_t> ends_{0};
  std::atomic<int> pending_{0};
  std::atomic<long> generation_{0};
  std::atomic<bool> stop_{false};
  std::exception_ptr error_;
};

}  // namespace posa
