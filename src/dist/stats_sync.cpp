#include "posa/dist/stats_sync.hpp"

#include "posa/core/error.hpp"

namespace posa::dist {

StatsSync::StatsSync(Index dim) : agreed_(dim), pending_(dim) {}

void StatsSync::synchronize(Communicator& comm, env::RunningMeanStd& in_use) {
  POSA_REQUIRE(in_use.dim() == agreed_.dim(), "StatsSync: statistics of dimension " +
                                                  std::to_string(in_use.dim()) + ", expected " +
                                                  std::to_string(agreed_.dim()));
  const Index packed = pending_.packed_size();
  const auto ranks = static_cast<size_t>(comm.size());
  send_.resize(static_cast<size_t>(packed));
  recv_.resize(static_cast<size_t>(packed) * ranks);
  pending_.pack(send_.data());
  comm.all_gather(send_.data(), packed, recv_.data());
  for (size_t r = 0; r < ranks; ++r) agreed_.merge_packed(recv_.data() + r * packed);
  in_use = agreed_;
  pending_.clear();
}

void StatsSync::agree(const env::RunningMeanStd& in_use) {
  agreed_ = in_use;
  pending_.clear();
}

}  // namespace posa::dist
