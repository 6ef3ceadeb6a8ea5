#include "posa/env/env.hpp"

#include <cmath>

#include "posa/core/error.hpp"
#include "posa/io/bytes.hpp"

namespace posa::env {

void validate_and_clip(const Env& env, std::span<const double> action, std::span<double> clipped) {
  const auto m = static_cast<std::size_t>(env.act_dim());
  POSA_REQUIRE(action.size() == m, env.id() + ": action has " + std::to_string(action.size()) +
                                       " values, expected " + std::to_string(m));
  const VectorD& low = env.action_low();
  const VectorD& high = env.action_high();
  for (std::size_t i = 0; i < m; ++i) {
    const double a = action[i];
    POSA_REQUIRE(std::isfinite(a), env.id() + ": action[" + std::to_string(i) +
                                       "] is not finite (" + std::to_string(a) + ")");
    const auto ii = static_cast<Index>(i);
    clipped[i] = std::fmin(std::fmax(a, low[ii]), high[ii]);
  }
}

void Env::save_state(io::ByteWriter&) const {
  throw Error(id() + " cannot save its state");
}
void Env::load_state(io::ByteReader&) {
  throw Error(id() + " cannot load a saved state");
}

}  // namespace posa::env
