#include "posa/nn/param_spans.hpp"

#include <string>

#include "posa/core/error.hpp"

namespace posa::nn {

ParamSpans ParamSpans::whole(Index n) {
  ParamSpans live;
  live.add(0, n);
  return live;
}

void ParamSpans::add(Index begin, Index size) {
  POSA_REQUIRE(begin >= end() && size >= 0, "parameter span [" + std::to_string(begin) + ", " +
                                                std::to_string(begin + size) +
                                                ") is out of order or negative");
  if (size == 0) return;
  count_ += size;
  if (!spans_.empty() && begin == end()) {
    spans_.back().size += size;
    return;
  }
  spans_.push_back({begin, size});
}

namespace {

void require_fits(const ParamSpans& live, const Vector& v) {
  POSA_REQUIRE(live.end() <= v.size(), "parameter spans reach entry " + std::to_string(live.end()) +
                                           " of a vector of " + std::to_string(v.size()));
}

}  // namespace

void zero(const ParamSpans& live, Vector& v) {
  require_fits(live, v);
  for (const Span& s : live.spans()) v.segment(s.begin, s.size).setZero();
}

void add(const ParamSpans& live, Vector& dst, const Vector& src) {
  require_fits(live, dst);
  require_fits(live, src);
  for (const Span& s : live.spans()) dst.segment(s.begin, s.size) += src.segment(s.begin, s.size);
}

void scale(const ParamSpans& live, Vector& v, Scalar factor) {
  require_fits(live, v);
  for (const Span& s : live.spans()) v.segment(s.begin, s.size) *= factor;
}

double squared_norm(const ParamSpans& live, const Vector& v) {
  require_fits(live, v);
  // The whole vector's own expression, so that a dense run's norm (and
  // with it the clip and every step after it) is what it was.
  if (live.is_whole(v.size())) return v.cast<double>().squaredNorm();
  double sum = 0.0;
  for (const Span& s : live.spans()) sum += v.segment(s.begin, s.size).cast<double>().squaredNorm();
  return sum;
}

}  // namespace posa::nn
