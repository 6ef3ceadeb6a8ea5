#include "posa/core/thread_pool.hpp"

#include <chrono>

#include "posa/core/error.hpp"

namespace posa {

ThreadPool::ThreadPool(int num_threads) {
  POSA_REQUIRE(num_threads >= 1,
               "thread count must be at least 1, got " + std::to_string(num_threads));
  for (int w = 1; w < num_threads; ++w) workers_.emplace_back([this, w] { work(w); });
}

ThreadPool::~ThreadPool() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_.store(true, std::memory_order_release);
  }
  start_.notify_all();
  for (auto& t : workers_) t.join();
}

namespace {

constexpr std::chrono::microseconds kSpin{200};

inline void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#endif
}

// Spins until done() or kSpin has passed; true when done() held.
template <class Done>
bool spin_until(Done done) {
  const auto until = std::chrono::steady_clock::now() + kSpin;
  for (;;) {
    for (int i = 0; i < 64; ++i) {
      if (done()) return true;
      cpu_relax();
    }
    if (std::chrono::steady_clock::now() >= until) return done();
  }
}

}  // namespace

int ThreadPool::claim(int worker) {
  if (workers_.size() != 1) {
    const int i = next_.fetch_add(1, std::memory_order_relaxed);
    return i < tasks_ ? i : -1;
  }
  std::uint64_t ends = ends_.load(std::memory_order_relaxed);
  for (;;) {
    const auto front = static_cast<std::uint32_t>(ends >> 32);
    const auto back = static_cast<std::uint32_t>(ends);  // one past the last unclaimed task
    if (front >= back) return -1;
    const std::uint64_t next = worker == 0 ? (std::uint64_t{front + 1} << 32) | back
                                           : (std::uint64_t{front} << 32) | (back - 1);
    if (ends_.compare_exchange_weak(ends, next, std::memory_order_relaxed))
      return static_cast<int>(worker == 0 ? front : back - 1);
  }
}

void ThreadPool::run_share(int worker) {
  for (int i = claim(worker); i >= 0; i = claim(worker)) {
    try {
      (*job_)(i);
    } catch (...) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!error_) error_ = std::current_exception();
    }
  }
}

void ThreadPool::work(int worker) {
  long seen = 0;
  for (;;) {
    const auto started = [&] {
      return stop_.load(std::memory_order_acquire) ||
             generation_.load(std::memory_order_acquire) != seen;
    };
    if (!spin_until(started)) {
      std::unique_lock<std::mutex> lock(mutex_);
      start_.wait(lock, started);
    }
    if (stop_.load(std::memory_order_acquire)) return;
    seen = generation_.load(std::memory_order_acquire);
    run_share(worker);
    if (pending_.fetch_sub(1, std::memory_order_acq_rel) == 1) {
      // Under the mutex, so the caller cannot miss the notification between
      // testing pending_ and going to sleep.
      std::lock_guard<std::mutex> lock(mutex_);
      done_.notify_one();
    }
  }
}

void ThreadPool::run(int n, const std::function<void(int)>& fn) {
  if (workers_.empty()) {
    for (int i = 0; i < n; ++i) fn(i);
    return;
  }
  job_ = &fn;
  tasks_ = n;
  error_ = nullptr;
  next_.store(0, std::memory_order_relaxed);
  ends_.store(static_cast<std::uint64_t>(n), std::memory_order_relaxed);  // front 0, back n
  pending_.store(static_cast<int>(workers_.size()), std::memory_order_relaxed);
  {
    // The release publishes the job to spinning workers; the mutex to
    // sleeping ones.
    std::lock_guard<std::mutex> lock(mutex_);
    generation_.fetch_add(1, std::memory_order_release);
  }
  start_.notify_all();
  run_share(0);
  const auto finished = [&] { return pending_.load(std::memory_order_acquire) == 0; };
  if (!spin_until(finished)) {
    std::unique_lock<std::mutex> lock(mutex_);
    done_.wait(lock, finished);
  }
  job_ = nullptr;
  if (error_) {
    std::exception_ptr e = error_;
    error_ = nullptr;
    std::rethrow_exception(e);
  }
}

}  // namespace posa
