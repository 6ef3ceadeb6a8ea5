#include "posa/dist/communicator.hpp"

#include <algorithm>
#include <cstdlib>

#include "posa/core/error.hpp"
#ifdef POSA_HAVE_MPI
#include "mpi_world.hpp"
#endif

namespace posa::dist {

void SingleProcess::all_gather(const double* send, Index n, double* recv) {
  std::copy(send, send + n, recv);
}

Communicator& single_process() {
  static SingleProcess one;
  return one;
}

bool built_with_mpi() {
#ifdef POSA_HAVE_MPI
  return true;
#else
  return false;
#endif
}

bool launched_by_mpi() {
  // Open MPI, then the PMI variables of MPICH-family launchers and PMIx.
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK"}) {
    if (std::getenv(name) != nullptr) return true;
  }
  return false;
}

Communicator& world() {
  if (!launched_by_mpi()) return single_process();
#ifdef POSA_HAVE_MPI
  return mpi_world();
#else
  throw Error(
      "started by an MPI launcher, but this posa was built without MPI (install libopenmpi-dev "
      "and rebuild with -DPOSA_WITH_MPI=ON)");
#endif
}

bool distributed() {
#ifdef POSA_HAVE_MPI
  return mpi_distributed();
#else
  return false;
#endif
}

void abort_job(int code) {
#ifdef POSA_HAVE_MPI
  if (mpi_distributed()) mpi_abort(code);
#endif
  std::exit(code);
}

}  // namespace posa::dist
