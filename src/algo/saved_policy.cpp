#include "posa/algo/saved_policy.hpp"

#include <nlohmann/json.hpp>

#include "posa/algo/trainer.hpp"
#include "posa/core/error.hpp"
#include "posa/io/bytes.hpp"
#include "posa/io/checkpoint.hpp"

namespace posa::algo {

void SavedPolicy::observe(const Eigen::Ref<const MatrixD>& raw, Matrix& out) {
  if (spec.normalize_obs) {
    obs_norm.normalize(raw, out, false);
  } else {
    out = raw.cast<Scalar>();
  }
}

SavedPolicy current_policy(const Trainer& trainer) {
  const env::Env& task = trainer.envs().env(0);
  return {.spec = trainer.spec(),
          .policy = trainer.policy(),
          .obs_norm = trainer.obs_normalizer(),
          .iteration = trainer.iteration(),
          .total_steps = trainer.total_steps(),
          .action_low = task.action_low(),
          .action_high = task.action_high()};
}

RunSpec read_spec(const io::Checkpoint& ck) {
  const auto& bytes = ck.get("config");
  RunSpec spec;
  try {
    from_json(nlohmann::json::parse(bytes.begin(), bytes.end()), spec);
  } catch (const nlohmann::json::exception& e) {
    throw Error(std::string("checkpoint configuration is not valid JSON: ") + e.what());
  }
  POSA_REQUIRE(spec.covariance.has_value(), "checkpoint configuration has no covariance");
  return spec;
}

SavedPolicy read_policy(const io::Checkpoint& ck) {
  RunSpec spec = read_spec(ck);
  // The policy section starts with its sizes.
  io::ByteReader sizes(ck.get("policy"), "checkpoint section 'policy'");
  policy::GaussianPolicyConfig pc;
  pc.obs_dim = sizes.get<std::int64_t>();
  pc.act_dim = sizes.get<std::int64_t>();
  POSA_REQUIRE(pc.obs_dim > 0 && pc.act_dim > 0, "checkpoint section 'policy' has no sizes");
  pc.hidden = {spec.policy_hidden.begin(), spec.policy_hidden.end()};
  pc.activation = spec.activation;
  pc.covariance = *spec.covariance;
  pc.init_log_std = spec.init_log_std;
  SavedPolicy saved{
      .spec = spec,
      .policy = policy::GaussianPolicy(pc, Partition::single_block(static_cast<int>(pc.act_dim))),
      .obs_norm = env::ObsNormalizer(pc.obs_dim, spec.obs_clip),
      .iteration = 0,
      .total_steps = 0,
      .action_low = {},
      .action_high = {}};
  io::ByteReader policy(ck.get("policy"), "checkpoint section 'policy'");
  saved.policy.load(policy);
  io::ByteReader norm(ck.get("normalizers"), "checkpoint section 'normalizers'");
  saved.obs_norm.load(norm);
  io::ByteReader progress(ck.get("progress"), "checkpoint section 'progress'");
  saved.iteration = progress.get<std::int64_t>();
  saved.total_steps = progress.get<std::int64_t>();
  if (ck.has("action_bounds")) {
    io::ByteReader bounds(ck.get("action_bounds"), "checkpoint section 'action_bounds'");
    saved.action_low = bounds.get_matrix<double>(pc.act_dim, 1, "action low bounds");
    saved.action_high = bounds.get_matrix<double>(pc.act_dim, 1, "action high bounds");
    bounds.expect_end();
  }
  return saved;
}

void check_run_config(const std::filesystem::path& run_dir, const RunSpec& spec,
                      const std::filesystem::path& checkpoint) {
  const auto path = run_dir / "config.json";
  if (!std::filesystem::exists(path)) return;
  const std::vector<std::uint8_t> bytes = io::read_file(path);
  RunSpec recorded;
  try {
    from_json(nlohmann::json::parse(bytes.begin(), bytes.end()), recorded);
  } catch (const nlohmann::json::exception& e) {
    throw Error(path.string() + " is not valid JSON: " + e.what());
  }
  for (const Setting& s : settings()) {
    if (may_change_on_resume(s.name) || s.text(spec) == s.text(recorded)) continue;
    throw Error(checkpoint.string() + " is not the run of " + path.string() + ": its " +
                std::string(s.name) + " is '" + s.text(spec) + "' where config.json has '" +
                s.text(recorded) + "' (a checkpoint copied from another run?)");
  }
}

SavedPolicy read_best_policy(const std::filesystem::path& run_dir) {
  const auto path = run_dir / "best.posa";
  POSA_REQUIRE(std::filesystem::exists(path),
               run_dir.string() + ": no best.posa there (train with eval_every to keep one)");
  SavedPolicy saved = read_policy(io::Checkpoint::read(path));
  check_run_config(run_dir, saved.spec, path);
  return saved;
}

SavedPolicy read_policy(const std::filesystem::path& run_dir) {
  const auto path = run_dir / "checkpoint.posa";
  POSA_REQUIRE(std::filesystem::exists(path), run_dir.string() + ": no checkpoint.posa there");
  SavedPolicy saved = read_policy(io::Checkpoint::read(path));
  check_run_config(run_dir, saved.spec, path);
  return saved;
}

}  // namespace posa::algo
