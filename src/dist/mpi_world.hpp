#pragma once
// The MPI side of communicator.cpp (built only with POSA_WITH_MPI).

#include "posa/dist/communicator.hpp"

namespace posa::dist {

Communicator& mpi_world();
bool mpi_distributed();
[[noreturn]] void mpi_abort(int code);

}  // namespace posa::dist
