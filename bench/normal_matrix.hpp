#pragma once
// The benchmarks' random inputs: a rows x cols matrix of standard normal
// draws, column by column.

#include "posa/core/rng.hpp"
#include "posa/core/types.hpp"

namespace posa::bench {

inline Matrix normal_matrix(Index rows, Index cols, Rng& rng) {
  Matrix out(rows, cols);
  for (Index j = 0; j < cols; ++j)
    for (Index i = 0; i < rows; ++i) out(i, j) = static_cast<Scalar>(rng.normal());
  return out;
}

}  // namespace posa::bench
