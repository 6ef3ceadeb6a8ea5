#pragma once
// The collective operations of data-parallel training. Every worker (rank)
// collects its own rollouts; gradients, Hessian statistics and normaliser
// statistics are combined with these collectives, so that every rank
// applies the identical update. One process is the single-rank case, in
// which every collective is the identity and costs nothing; under mpirun
// the world communicator is MPI's (Open MPI on Debian).

#include <cstdint>
#include <vector>

#include "posa/core/types.hpp"

namespace posa::dist {

class Communicator {
 public:
  virtual ~Communicator() = default;
  [[nodiscard]] virtual int rank() const = 0;
  [[nodiscard]] virtual int size() const = 0;

  // Element-wise sums over all ranks, in place. Every rank receives the
  // same values, bit for bit, which keeps the ranks' parameters identical.
  virtual void sum(float* data, Index n) = 0;
  virtual void sum(double* data, Index n) = 0;
  // True on every rank when `flag` is true on any.
  virtual bool any(bool flag) = 0;
  // Every rank contributes n doubles; recv (size() * n) receives all
  // contributions in rank order, on every rank.
  virtual void all_gather(const double* send, Index n, double* recv) = 0;
  // Rank 0 receives every rank's bytes, in rank order; the other ranks
  // receive an empty list.
  virtual std::vector<std::vector<std::uint8_t>> gather_bytes(
      const std::vector<std::uint8_t>& mine) = 0;
  // Rank 0's bytes replace `bytes` on every rank.
  virtual void broadcast_bytes(std::vector<std::uint8_t>& bytes) = 0;

  // Seconds spent inside collectives so far, waiting for other ranks
  // included: the communication cost of a run.
  [[nodiscard]] double seconds() const { return seconds_; }

 protected:
  double seconds_ = 0.0;
};

// One process: rank 0 of 1.
class SingleProcess final : public Communicator {
 public:
  [[nodiscard]] int rank() const override { return 0; }
  [[nodiscard]] int size() const override { return 1; }
  void sum(float*, Index) override {}
  void sum(double*, Index) override {}
  bool any(bool flag) override { return flag; }
  void all_gather(const double* send, Index n, double* recv) override;
  std::vector<std::vector<std::uint8_t>> gather_bytes(
      const std::vector<std::uint8_t>& mine) override {
    return {mine};
  }
  void broadcast_bytes(std::vector<std::uint8_t>&) override {}
};

// A process-wide single-process communicator (for code that was given none).
Communicator& single_process();

// Whether this posa was built with MPI support.
bool built_with_mpi();
// Whether this process was started by an MPI launcher (mpirun, mpiexec):
// its environment names a job of several processes.
bool launched_by_mpi();
// The communicator of this process: MPI's world communicator when launched
// by an MPI launcher (initialising MPI on the first call, finalising it at
// exit), else single_process(). An Error when launched by mpirun but built
// without MPI.
Communicator& world();
// Ends the whole job after an error: MPI_Abort when this process is one of
// several ranks (so that no rank waits forever in a collective), otherwise
// std::exit.
[[noreturn]] void abort_job(int code);
// Whether world() has been initialised with more than one rank.
bool distributed();

}  // namespace posa::dist
