#include "posa/algo/export_c.hpp"

#include <cctype>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "posa/core/error.hpp"
#include "posa/version.hpp"

namespace posa::algo {
namespace {

// Exact decimal forms: %.9g round-trips a float, %.17g a double.
std::string number(float v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.9gf", static_cast<double>(v));
  return buf;
}
std::string number(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

template <class Values>
void array(std::ostringstream& out, const char* type, const std::string& name, const Values& v,
           Index n) {
  out << "static const " << type << " " << name << "[" << n << "] = {";
  for (Index i = 0; i < n; ++i) out << (i % 6 == 0 ? "\n    " : " ") << number(v(i)) << ",";
  out << "\n};\n";
}

void check_name(const std::string& name) {
  const bool ok =
      !name.empty() && (std::isalpha(static_cast<unsigned char>(name[0])) || name[0] == '_');
  bool rest = true;
  for (char c : name) rest = rest && (std::isalnum(static_cast<unsigned char>(c)) || c == '_');
  POSA_REQUIRE(ok && rest, "export name '" + name + "' is not a C identifier");
}

void normaliser(std::ostringstream& out, const SavedPolicy& s, const std::string& p) {
  const Index n = s.policy.obs_dim();
  out << "#define " << p << "_NORMALIZE " << (s.spec.normalize_obs ? 1 : 0) << "\n";
  if (!s.spec.normalize_obs) return;
  const env::RunningMeanStd& st = s.obs_norm.stats();
  const VectorD std_dev = (st.var().array() + s.obs_norm.epsilon()).sqrt().matrix();
  array(out, "double", p + "_obs_mean", st.mean(), n);
  array(out, "double", p + "_obs_std", std_dev, n);
  out << "static const double " << p << "_obs_clip = " << number(s.obs_norm.clip()) << ";\n";
}

void layers(std::ostringstream& out, const SavedPolicy& s, const std::string& p) {
  const nn::MlpT<Scalar>& net = s.policy.mean_network();
  const Scalar* params = s.policy.params().data();
  for (Index l = 0; l < net.num_layers(); ++l) {
    // Row-major: row i holds the weights of output i.
    const Matrix w = net.weight(params, l);
    const Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> rows = w;
    const Eigen::Map<const Vector> flat(rows.data(), rows.size());
    array(out, "float", p + "_w" + std::to_string(l), flat, flat.size());
    array(out, "float", p + "_b" + std::to_string(l), net.bias(params, l), w.rows());
  }
}

void act_function(std::ostringstream& out, const SavedPolicy& s, const std::string& p) {
  const nn::MlpT<Scalar>& net = s.policy.mean_network();
  const auto& sizes = net.layer_sizes();
  Index widest = 0;
  for (Index d : sizes) widest = std::max(widest, d);
  const char* act =
      net.activation() == nn::Activation::kTanh ? "tanhf(v)" : "(v > 0.0f ? v : 0.0f)";
  out << "\nstatic void " << p
      << "_layer(const float* w, const float* b, int in, int out, const float* x,\n"
      << "    float* y, int hidden) {\n"
      << "  for (int i = 0; i < out; ++i) {\n"
      << "    float v = b[i];\n"
      << "    for (int j = 0; j < in; ++j) v += w[i * in + j] * x[j];\n"
      << "    y[i] = hidden ? " << act << " : v;\n"
      << "  }\n}\n\n"
      << "static void " << p << "_act(const double obs[" << p << "_OBS_DIM], double action[" << p
      << "_ACT_DIM]) {\n"
      << "  float a[" << widest << "], b[" << widest << "];\n"
      << "  for (int i = 0; i < " << p << "_OBS_DIM; ++i) {\n"
      << "#if " << p << "_NORMALIZE\n"
      << "    double z = (obs[i] - " << p << "_obs_mean[i]) / " << p << "_obs_std[i];\n"
      << "    z = z < -" << p << "_obs_clip ? -" << p << "_obs_clip : z > " << p << "_obs_clip ? "
      << p << "_obs_clip : z;\n"
      << "    a[i] = (float)z;\n"
      << "#else\n"
      << "    a[i] = (float)obs[i];\n"
      << "#endif\n"
      << "  }\n";
  for (Index l = 0; l < net.num_layers(); ++l) {
    const char* x = l % 2 == 0 ? "a" : "b";
    const char* y = l % 2 == 0 ? "b" : "a";
    out << "  " << p << "_layer(" << p << "_w" << l << ", " << p << "_b" << l << ", " << sizes[l]
        << ", " << sizes[l + 1] << ", " << x << ", " << y << ", "
        << (l + 1 < net.num_layers() ? 1 : 0) << ");\n";
  }
  const char* last = net.num_layers() % 2 == 1 ? "b" : "a";
  out << "  for (int i = 0; i < " << p << "_ACT_DIM; ++i) {\n"
      << "    double v = (double)" << last << "[i];\n"
      << "    action[i] = v < " << p << "_action_low[i] ? " << p << "_action_low[i] : v > " << p
      << "_action_high[i] ? " << p << "_action_high[i] : v;\n"
      << "  }\n}\n";
}

}  // namespace

std::string export_c_header(const SavedPolicy& saved, const VectorD& low, const VectorD& high,
                            const std::string& name) {
  check_name(name);
  const Index n = saved.policy.obs_dim(), m = saved.policy.act_dim();
  POSA_REQUIRE(
      low.size() == m && high.size() == m,
      "export: the task's bounds do not fit the policy's " + std::to_string(m) + " actions");
  std::string guard = name;
  for (char& c : guard) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  std::ostringstream out;
  out << "/* " << name << ": a policy exported by posa " << kVersion
      << " (posa export) from a run of " << saved.spec.env << ", "
      << estimator::preset_name(saved.spec.estimator) << ", seed " << saved.spec.seed << ", after "
      << saved.total_steps << " steps.\n"
      << "   " << name << "_act(obs, action): the deterministic action, clipped to the bounds.\n"
      << "   C99; needs <math.h> (-lm). */\n"
      << "#ifndef " << guard << "_H\n#define " << guard << "_H\n\n#include <math.h>\n\n"
      << "#define " << name << "_OBS_DIM " << n << "\n#define " << name << "_ACT_DIM " << m << "\n";
  normaliser(out, saved, name);
  layers(out, saved, name);
  array(out, "double", name + "_action_low", low, m);
  array(out, "double", name + "_action_high", high, m);
  act_function(out, saved, name);
  out << "\n#endif /* " << guard << "_H */\n";
  return out.str();
}

}  // namespace posa::algo
