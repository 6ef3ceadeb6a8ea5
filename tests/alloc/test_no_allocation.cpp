// The training loop must not allocate per environment step or per
// minibatch. This binary replaces the C allocator (every heap allocation in
// the process, operator new and Eigen's aligned buffers included, ends in
// one of these functions) with a counting one, and checks that the
// allocations of one training iteration do not grow with the number of
// steps, epochs or critic minibatches.
//
// It is its own executable because the sanitizer build replaces the
// allocator itself; CMake leaves it out there.

#include <gtest/gtest.h>

#include <atomic>
#include <cstddef>
#include <cstdlib>

#include "posa/algo/trainer.hpp"

extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* __libc_memalign(std::size_t, std::size_t);
void __libc_free(void*);
}

namespace {
std::atomic<long> g_allocations{0};
}

extern "C" {
void* malloc(std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_malloc(n);
}
void* calloc(std::size_t n, std::size_t size) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_calloc(n, size);
}
void* realloc(void* p, std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_realloc(p, n);
}
void* memalign(std::size_t alignment, std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_memalign(alignment, n);
}
void* aligned_alloc(std::size_t alignment, std::size_t n) {
  return memalign(alignment, n);
}
int posix_memalign(void** out, std::size_t alignment, std::size_t n) {
  void* p = memalign(alignment, n);
  if (p == nullptr) return 12;  // ENOMEM
  *out = p;
  return 0;
}
void free(void* p) {
  __libc_free(p);
}
}

namespace posa::algo {
namespace {

struct Shape {
  int steps_per_env = 64;
  int epochs = 2;
  int critic_epochs = 2;
};

struct Case {
  const char* env;
  const char* estimator;
  const char* subspaces;  // "" for the preset's
  const char* baseline;
  const char* units = "raw";   // critic_action_units
  bool shrink_blocks = false;  // critic_shrink_blocks
  bool time_input = false;
  bool kl_target = false;  // the KL-targeted learning rate (kl_target 0.01)
};

// Allocations made by one training iteration once the buffers have their
// final sizes (the critic's replay is full), for a run of the given shape.
long allocations_per_iteration(const Case& run, Shape shape) {
  RunSpec c;
  c.env = run.env;
  algo::set_setting(c, "estimator", run.estimator);
  algo::set_setting(c, "subspaces", run.subspaces);
  algo::set_setting(c, "baseline", run.baseline);
  algo::set_setting(c, "critic_action_units", run.units);
  c.critic_shrink_blocks = run.shrink_blocks;
  c.time_input = run.time_input;
  if (run.kl_target) {
    c.kl_target = 0.01;
    c.anneal_lr = false;
  }
  c.envs = 2;
  c.threads = 2;
  c.steps_per_iteration = shape.steps_per_env * c.envs;
  c.minibatches = 4;
  c.epochs = shape.epochs;
  c.critic_epochs = shape.critic_epochs;
  c.critic_minibatches = 4;
  c.partition_warmup = 0;
  c.steps = 8L * c.steps_per_iteration;
  Trainer trainer(c);
  for (int i = 0; i <= c.critic_replay; ++i) trainer.iterate();
  const long before = g_allocations.load();
  const IterationStats stats = trainer.iterate();
  const long made = g_allocations.load() - before;
  EXPECT_GT(stats.total_steps, 0);
  return made;
}

TEST(NoAllocation, CountingAllocatorSeesAllocations) {
  const long before = g_allocations.load();
  auto* v = new std::vector<double>(100);
  Vector x = Vector::Zero(1000);  // Eigen's aligned heap buffer
  EXPECT_GE(g_allocations.load() - before, 3);
  delete v;
  EXPECT_EQ(x.sum(), 0.0f);
}

// Every estimator whose partition is fixed: a whole iteration (rollout,
// advantages, baselines, update, critic fit) makes the same few
// allocations whatever the rollout length or the number of epochs, and
// they are per iteration: the partition's text in the returned stats,
// which outgrows the short-string buffer for more than a few blocks.
class NoAllocationTest : public ::testing::TestWithParam<Case> {};

TEST_P(NoAllocationTest, SteadyStateIterationDoesNotAllocateInItsLoops) {
  const Case run = GetParam();
  const long base = allocations_per_iteration(run, {});
  EXPECT_LE(base, 1);
  EXPECT_EQ(allocations_per_iteration(run, {.steps_per_env = 256}), base);
  EXPECT_EQ(allocations_per_iteration(run, {.epochs = 6, .critic_epochs = 6}), base);
}

INSTANTIATE_TEST_SUITE_P(
    Presets, NoAllocationTest,
    ::testing::Values(Case{"Hopper-v4", "ppo", "", ""}, Case{"Hopper-v4", "gadb", "", ""},
                      Case{"Quadratic-m12-k3", "adfb", "", ""},
                      Case{"Quadratic-m12-k3", "asdg", "true", ""},
                      Case{"Quadratic-m12-k3", "asdg", "true", "stein"},
                      Case{"Quadratic-m12-k3", "asdg", "true", "", "policy"},
                      Case{"Hopper-v4", "gadb", "", "", "policy"},
                      Case{"Quadratic-m12-k3", "adfb", "", "", "raw", true},
                      Case{"PointMass-n6:collision=1", "asdg", "true", ""},
                      // The time input, with truncations in the rollout.
                      Case{"Quadratic-m12-k3:horizon=50", "asdg", "true", "", "policy", false,
                           true},
                      Case{"Hopper-v4", "gadb", "", "", "raw", false, true},

                      Case{"Hopper-v4", "ppo", "", "", "raw", false, false, true}));

// A learned partition: the partition learner's split runs once per
// iteration and builds its partition on the heap; nothing in the step or
// minibatch loops does. With 512 steps and 48 minibatches per iteration,
// one allocation per step or minibatch would show far above the bound.
TEST(NoAllocation, LearnedPartitionAllocatesOnlyOncePerIteration) {
  for (const Case run :
       {Case{"Quadratic-m12-k3", "asdg", "auto", ""}, Case{"2x-Hopper-v4", "asdg", "2", ""},
        Case{"Quadratic-m12-k3", "asdg", "auto", "", "policy"},
        Case{"Quadratic-m12-k3", "asdg", "auto", "", "policy", true}})
    for (const Shape shape :
         {Shape{}, Shape{.steps_per_env = 256}, Shape{.epochs = 6, .critic_epochs = 6}}) {
      const long made = allocations_per_iteration(run, shape);
      EXPECT_LT(made, 150) << "steps " << shape.steps_per_env << ", epochs " << shape.epochs;
    }
}

}  // namespace
}  // namespace posa::algo
