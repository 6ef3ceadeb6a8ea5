#pragma once
// Running statistics shared by several ranks (the observation normaliser's
// and the reward scaler's). During an iteration each rank normalises with
// the statistics all ranks agreed on plus its own new data; at the end of
// the iteration every rank's new data is merged, in rank order, onto the
// agreed statistics with the exact parallel formula, so that afterwards
// every rank holds the same statistics, equal to those of all the data.

#include <vector>

#include "posa/dist/communicator.hpp"
#include "posa/env/normalize.hpp"

namespace posa::dist {

class StatsSync {
 public:
  explicit StatsSync(Index dim = 0);

  // This rank's data since the last synchronisation; whoever updates the
  // statistics in use updates this too.
  [[nodiscard]] env::RunningMeanStd& pending() { return pending_; }

  // Makes `in_use` the agreed statistics merged with every rank's pending
  // data, on every rank, and clears the pending data. A collective: every
  // rank calls it at the same point. Allocates nothing after the first call.
  void synchronize(Communicator& comm, env::RunningMeanStd& in_use);
  // Takes `in_use` as agreed by all ranks (after loading a checkpoint).
  void agree(const env::RunningMeanStd& in_use);

 private:
  env::RunningMeanStd agreed_, pending_;
  std::vector<double> send_, recv_;
};

}  // namespace posa::dist
