// MPI's world communicator (built only with POSA_WITH_MPI). Collectives
// are called from the main thread only (MPI_THREAD_FUNNELED).

#include "mpi_world.hpp"

#include <mpi.h>

#include <chrono>
#include <cstdio>
#include <limits>
#include <memory>

#include "posa/core/error.hpp"
#include "posa/dist/communicator.hpp"

namespace posa::dist {
namespace {

void check(int code, const char* what) {
  if (code == MPI_SUCCESS) return;
  char text[MPI_MAX_ERROR_STRING];
  int len = 0;
  MPI_Error_string(code, text, &len);
  throw Error(std::string("MPI ") + what +
              " failed: " + std::string(text, static_cast<size_t>(len)));
}

int to_int(Index n, const char* what) {
  POSA_REQUIRE(
      n >= 0 && n <= std::numeric_limits<int>::max(),
      std::string("MPI ") + what + ": message of " + std::to_string(n) + " elements is too large");
  return static_cast<int>(n);
}

// Adds the wall-clock time of a collective to the communicator's total.
class Timed {
 public:
  explicit Timed(double& total) : total_(total), start_(std::chrono::steady_clock::now()) {}
  ~Timed() {
    total_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }
  Timed(const Timed&) = delete;
  Timed& operator=(const Timed&) = delete;

 private:
  double& total_;
  std::chrono::steady_clock::time_point start_;
};

class MpiWorld final : public Communicator {
 public:
  MpiWorld() {
    int provided = 0;
    check(MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided), "initialisation");
    // Errors come back as codes (and become posa Errors) instead of
    // aborting inside MPI without a message of ours.
    MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
    MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
    MPI_Comm_size(MPI_COMM_WORLD, &size_);
  }
  ~MpiWorld() override {
    int finalized = 0;
    MPI_Finalized(&finalized);
    if (finalized == 0) MPI_Finalize();
  }
  MpiWorld(const MpiWorld&) = delete;
  MpiWorld& operator=(const MpiWorld&) = delete;

  [[nodiscard]] int rank() const override { return rank_; }
  [[nodiscard]] int size() const override { return size_; }

  // MPI_Allreduce delivers the same result to every rank: each element is
  // reduced once and distributed, or reduced pairwise in commutative order
  // (a + b == b + a in IEEE arithmetic).
  void sum(float* data, Index n) override {
    Timed t(seconds_);
    check(MPI_Allreduce(MPI_IN_PLACE, data, to_int(n, "sum"), MPI_FLOAT, MPI_SUM, MPI_COMM_WORLD),
          "all-reduce");
  }
  void sum(double* data, Index n) override {
    Timed t(seconds_);
    check(MPI_Allreduce(MPI_IN_PLACE, data, to_int(n, "sum"), MPI_DOUBLE, MPI_SUM, MPI_COMM_WORLD),
          "all-reduce");
  }
  bool any(bool flag) override {
    Timed t(seconds_);
    int value = flag ? 1 : 0;
    check(MPI_Allreduce(MPI_IN_PLACE, &value, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD), "all-reduce");
    return value != 0;
  }
  void all_gather(const double* send, Index n, double* recv) override {
    Timed t(seconds_);
    const int count = to_int(n, "all-gather");
    check(MPI_Allgather(send, count, MPI_DOUBLE, recv, count, MPI_DOUBLE, MPI_COMM_WORLD),
          "all-gather");
  }
  std::vector<std::vector<std::uint8_t>> gather_bytes(
      const std::vector<std::uint8_t>& mine) override {
    Timed t(seconds_);
    const int len = to_int(static_cast<Index>(mine.size()), "gather");
    std::vector<int> lens(rank_ == 0 ? static_cast<size_t>(size_) : 0);
    check(MPI_Gather(&len, 1, MPI_INT, lens.data(), 1, MPI_INT, 0, MPI_COMM_WORLD), "gather");
    std::vector<int> offsets(lens.size());
    long total = 0;
    for (size_t r = 0; r < lens.size(); ++r) {
      offsets[r] = to_int(total, "gather");
      total += lens[r];
    }
    std::vector<std::uint8_t> all(static_cast<size_t>(total));
    check(MPI_Gatherv(mine.data(), len, MPI_BYTE, all.data(), lens.data(), offsets.data(), MPI_BYTE,
                      0, MPI_COMM_WORLD),
          "gather");
    std::vector<std::vector<std::uint8_t>> out;
    for (size_t r = 0; r < lens.size(); ++r) {
      const auto begin = all.begin() + offsets[r];
      out.emplace_back(begin, begin + lens[r]);
    }
    return out;
  }
  void broadcast_bytes(std::vector<std::uint8_t>& bytes) override {
    Timed t(seconds_);
    long len = static_cast<long>(bytes.size());
    check(MPI_Bcast(&len, 1, MPI_LONG, 0, MPI_COMM_WORLD), "broadcast");
    bytes.resize(static_cast<size_t>(len));
    check(MPI_Bcast(bytes.data(), to_int(len, "broadcast"), MPI_BYTE, 0, MPI_COMM_WORLD),
          "broadcast");
  }

 private:
  int rank_ = 0, size_ = 1;
};

std::unique_ptr<MpiWorld>& instance() {
  static std::unique_ptr<MpiWorld> world;
  return world;
}

}  // namespace

Communicator& mpi_world() {
  auto& w = instance();
  if (!w) w = std::make_unique<MpiWorld>();
  return *w;
}

bool mpi_distributed() {
  const auto& w = instance();
  return w && w->size() > 1;
}

void mpi_abort(int code) {
  std::fflush(stderr);
  MPI_Abort(MPI_COMM_WORLD, code);
  std::exit(code);  // MPI_Abort does not return; this keeps [[noreturn]] honest
}

}  // namespace posa::dist
