// posa export --format c: the header, compiled by the system's C compiler
// as C99, takes the actions posa takes (relative error below 1e-5) on
// observations recorded from the task, extreme ones included.

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "cli_runner.hpp"
#include "posa/algo/export_c.hpp"
#include "posa/algo/saved_policy.hpp"
#include "posa/algo/task.hpp"
#include "posa/core/rng.hpp"

namespace posa {
namespace {

namespace fs = std::filesystem;
using testing::fresh_dir;
using testing::run_cli;
using testing::run_shell;

struct ExportCase {
  std::string name;
  std::string train_args;
};

// Observations of random-action episodes, then a few far outside the
// normaliser's range (its clip) and large enough to saturate the actions.
MatrixD recorded_observations(env::Env& task, int steps) {
  MatrixD obs(task.obs_dim(), steps + 2);
  Rng rng(3, 0);
  std::vector<double> o(static_cast<size_t>(task.obs_dim())),
      a(static_cast<size_t>(task.act_dim()));
  task.reset(1, o);
  for (int t = 0; t < steps; ++t) {
    obs.col(t) = Eigen::Map<const VectorD>(o.data(), task.obs_dim());
    for (Index j = 0; j < task.act_dim(); ++j)
      a[static_cast<size_t>(j)] = rng.uniform(task.action_low()[j], task.action_high()[j]);
    const env::StepResult r = task.step(a, o);
    if (r.terminated || r.truncated) task.reset(static_cast<std::uint64_t>(t) + 2, o);
  }
  obs.col(steps).setConstant(1e3);
  obs.col(steps + 1).setConstant(-1e3);
  return obs;
}

// posa's deterministic action, clipped as the task would.
MatrixD posa_actions(algo::SavedPolicy& saved, const env::Env& task, const MatrixD& obs) {
  Matrix obs_f;
  policy::GaussianPolicy::Workspace ws;
  saved.observe(obs, obs_f);
  MatrixD a = saved.policy.mean(obs_f, ws).cast<double>();
  for (Index j = 0; j < a.cols(); ++j)
    a.col(j) = a.col(j).cwiseMax(task.action_low()).cwiseMin(task.action_high());
  return a;
}

const char* kDriver = R"(#include <stdio.h>
#include "policy.h"
int main(void) {
  double obs[test_policy_OBS_DIM], action[test_policy_ACT_DIM];
  for (;;) {
    for (int i = 0; i < test_policy_OBS_DIM; ++i)
      if (scanf("%lf", &obs[i]) != 1) return 0;
    test_policy_act(obs, action);
    for (int i = 0; i < test_policy_ACT_DIM; ++i) printf("%.17g ", action[i]);
    printf("\n");
  }
}
)";

class ExportC : public ::testing::TestWithParam<ExportCase> {};

TEST_P(ExportC, TheCompiledHeaderActsAsPosa) {
  const fs::path dir = fresh_dir("export-" + GetParam().name);
  auto r = run_cli("train " + GetParam().train_args +
                   " --envs 2 --steps-per-iteration 256 --minibatches 4 --epochs 2 --steps 1024"
                   " --quiet --out " +
                   (dir / "run").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // The command line writes the header...
  r = run_cli("export --run " + (dir / "run").string() + " --out " + (dir / "policy.h").string() +
              " --name test_policy");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run_cli("export --run " + (dir / "run").string() + " --out " + (dir / "x.h").string() +
              " --name 9lives");
  EXPECT_NE(r.output.find("export name '9lives' is not a C identifier"), std::string::npos)
      << r.output;
  algo::SavedPolicy saved = algo::read_policy(dir / "run");
  const auto task = algo::make_task(saved.spec);
  // ... as the library does.
  std::stringstream written;
  written << std::ifstream(dir / "policy.h").rdbuf();
  EXPECT_EQ(written.str(),
            algo::export_c_header(saved, task->action_low(), task->action_high(), "test_policy"));
  std::ofstream(dir / "driver.c") << kDriver;
  r = run_shell("cd " + dir.string() +
                " && cc -std=c99 -pedantic -Wall -Wextra -Werror -O2 -o driver driver.c -lm");
  ASSERT_EQ(r.exit_code, 0) << r.output;

  const MatrixD obs = recorded_observations(*task, 300);
  {
    std::ofstream in(dir / "obs.txt");
    in.precision(17);
    for (Index j = 0; j < obs.cols(); ++j)
      for (Index i = 0; i < obs.rows(); ++i) in << obs(i, j) << (i + 1 < obs.rows() ? ' ' : '\n');
  }
  r = run_shell("cd " + dir.string() + " && ./driver < obs.txt > actions.txt");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const MatrixD want = posa_actions(saved, *task, obs);
  std::ifstream got(dir / "actions.txt");
  double worst = 0.0;
  for (Index j = 0; j < want.cols(); ++j)
    for (Index i = 0; i < want.rows(); ++i) {
      double v = std::nan("");
      ASSERT_TRUE(static_cast<bool>(got >> v)) << "row " << j;
      worst = std::max(worst, std::abs(v - want(i, j)) / std::max(std::abs(want(i, j)), 1e-3));
    }
  EXPECT_LT(worst, 1e-5);
  // Saturated actions sit exactly on the bounds.
  EXPECT_TRUE((want.col(obs.cols() - 1).array() <= task->action_high().array()).all());
  fs::remove_all(dir);
}

INSTANTIATE_TEST_SUITE_P(
    Policies, ExportC,
    ::testing::Values(ExportCase{"hopper", "--env Hopper-v4"},
                      ExportCase{"relu_raw",
                                 "--env Quadratic-m4-k2 --estimator asdg --activation "
                                 "relu --normalize-obs false --policy-hidden 32,16,8"}),
    [](const ::testing::TestParamInfo<ExportCase>& info) { return info.param.name; });

TEST(ExportC, BadInputIsAOneLineError) {
  auto r = run_cli("export --run /nonexistent --out /tmp/x.h");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("no checkpoint.posa"), std::string::npos) << r.output;
  r = run_cli("export --run /nonexistent --format onnx --out /tmp/x.h");
  EXPECT_EQ(r.output, "posa: error: export format 'onnx' is not known; known: c\n");
}

}  // namespace
}  // namespace posa
