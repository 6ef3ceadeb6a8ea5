#pragma once
// The parts of a flat parameter vector that can ever be nonzero, as sorted,
// disjoint spans, and the per-minibatch vector operations over them alone.
//
// A factored policy on PointMass-n500 (hidden layers of 500) has 2.0
// million mean-network weights and keeps 4,000 of them; the others are
// zero and no gradient ever reaches them (nn::MlpT::use_mask). Zeroing its
// gradients, adding the two threads' shares, their norm and the Adam step
// walked all 2.0 million entries once a minibatch: 58% of the samples of a
// factored PPO run (perf record, docs/RESULTS.md, "The factored policy's
// sparse layers"). Over the live spans they walk what the policy keeps,
// 7,000 entries in 3,498 spans, and factored PPO there trains at 4,001-
// 4,071 steps/s instead of 1,371-1,580 (posa bench, 2 threads;
// docs/RESULTS.md, "The factored policy's live parameters").
//
// A dense vector has one span, [0, n), and every operation below then does
// what the whole-vector operation does, in the same order and with the same
// rounding.

#include <vector>

#include "posa/core/types.hpp"

namespace posa::nn {

struct Span {
  Index begin = 0;
  Index size = 0;
};

class ParamSpans {
 public:
  ParamSpans() = default;
  // One span over all n entries.
  static ParamSpans whole(Index n);

  // Appends [begin, begin + size); begin must not lie before the end of
  // the last span. A span that starts where the last one ends extends it.
  void add(Index begin, Index size);

  [[nodiscard]] const std::vector<Span>& spans() const { return spans_; }
  // Entries covered by the spans.
  [[nodiscard]] Index count() const { return count_; }
  // The end of the last span (0 when there is none).
  [[nodiscard]] Index end() const {
    return spans_.empty() ? 0 : spans_.back().begin + spans_.back().size;
  }
  // True when the spans are exactly [0, n).
  [[nodiscard]] bool is_whole(Index n) const {
    return n == 0 ? spans_.empty()
                  : spans_.size() == 1 && spans_[0].begin == 0 && spans_[0].size == n;
  }

 private:
  std::vector<Span> spans_;
  Index count_ = 0;
};

// v's entries in the spans set to zero; the others are not written.
void zero(const ParamSpans& live, Vector& v);
// dst += src over the spans.
void add(const ParamSpans& live, Vector& dst, const Vector& src);
// v *= factor over the spans.
void scale(const ParamSpans& live, Vector& v, Scalar factor);
// The sum of the squares of v's entries in the spans, accumulated in
// double (one span over all of v: exactly v.cast<double>().squaredNorm()).
double squared_norm(const ParamSpans& live, const Vector& v);

}  // namespace posa::nn
