#include "posa/algo/saved_policy.hpp"

#include <nlohmann/json.hpp>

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
      .obs_norm = env::ObsNormalizer(pc.obs_dim, spec.obs_clip)};
  io::ByteReader policy(ck.get("policy"), "checkpoint section 'policy'");
  saved.policy.load(policy);
  io::ByteReader norm(ck.get("normalizers"), "checkpoint section 'normalizers'");
  saved.obs_norm.load(norm);
  io::ByteReader progress(ck.get("progress"), "checkpoint section 'progress'");
  saved.iteration = progress.get<std::int64_t>();
  saved.total_steps = progress.get<std::int64_t>();
  return saved;
}

SavedPolicy read_best_policy(const std::filesystem::path& run_dir) {
  const auto path = run_dir / "best.posa";
  POSA_REQUIRE(std::filesystem::exists(path),
               run_dir.string() + ": no best.posa there (train with eval_every to keep one)");
  return read_policy(io::Checkpoint::read(path));
}

SavedPolicy read_policy(const std::filesystem::path& run_dir) {
  const auto path = run_dir / "checkpoint.posa";
  POSA_REQUIRE(std::filesystem::exists(path), run_dir.string() + ": no checkpoint.posa there");
  return read_policy(io::Checkpoint::read(path));
}

}  // namespace posa::algo
