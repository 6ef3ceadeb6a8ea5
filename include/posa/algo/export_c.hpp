#pragma once
// A saved policy as a dependency-free C99 header (posa export --format c),
// for embedding in a controller. The header holds the mean network's
// weights, the frozen observation normaliser and the action bounds, and
// defines one function:
//
//   void NAME_act(const double obs[NAME_OBS_DIM], double action[NAME_ACT_DIM]);
//
// which computes what posa's deterministic action is: x = clip((obs -
// mean) / sqrt(var + eps), -c, c) as float (x = obs without normalisation),
// then every hidden layer h = act(W h + b) (tanh or relu) and the output
// layer W h + b in float, and finally the action clipped to the task's
// bounds. Only <math.h> is needed (link with -lm). Sums run in another
// order than posa's vectorised products, so actions agree to float
// rounding (tests/test_export.cpp: relative error below 1e-5).

#include <string>

#include "posa/algo/saved_policy.hpp"
#include "posa/core/types.hpp"

namespace posa::algo {

// `name` prefixes every symbol (a C identifier; an Error otherwise).
std::string export_c_header(const SavedPolicy& saved, const VectorD& action_low,
                            const VectorD& action_high, const std::string& name);

}  // namespace posa::algo
