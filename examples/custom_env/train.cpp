// Trains the reacher through posa's library: ./train_reacher [ITERATIONS]
// [ESTIMATOR]; prints one line per iteration and the final mean return.

#include <cstdio>
#include <memory>
#include <posa/algo/trainer.hpp>
#include <string>

#include "reacher.hpp"

int main(int argc, char** argv) {
  try {
    const int iterations = argc > 1 ? std::stoi(argv[1]) : 50;
    posa::algo::RunSpec spec;
    spec.env = "TwoLinkReacher-v0";  // the run's name; the factory below makes the task
    posa::algo::set_setting(spec, "estimator", argc > 2 ? argv[2] : "asdg");
    spec.steps_per_iteration = 2048;
    spec.steps = 2048L * iterations;
    posa::algo::Trainer trainer(spec, [] { return std::make_unique<reacher::TwoLinkReacher>(); });
    while (!trainer.done()) {
      const posa::algo::IterationStats s = trainer.iterate();
      std::printf("iteration %ld  steps %ld  return %.2f  %.0f steps/s\n", s.iteration,
                  s.total_steps, s.episode_return_mean, s.sps);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "train_reacher: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
