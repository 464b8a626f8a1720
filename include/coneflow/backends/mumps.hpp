// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// MUMPS (MUltifrontal Massively Parallel sparse direct Solver) over MPI as a LinearBackend, in
/// its centralised mode: rank 0 runs coneflow and holds S; MUMPS factors and solves it on every
/// rank of the communicator. The only coneflow header that includes MPI or MUMPS: link the CMake
/// target coneflow::mumps to use it. Not part of the umbrella header.
///
/// A program is run under `mpirun -np K` and looks like
/// @code
///   int main(int argc, char** argv) {
///     coneflow::backend::MumpsSession mpi(argc, argv);   // MPI_Init (if not yet initialised)
///     if (!mpi.is_root()) return mpi.serve();             // ranks 1..K-1: serve MUMPS's calls
///     ... coneflow as usual, with backend::Mumps as the LinearBackend ...
///   }  // the root's session tells the serving ranks to stop, then MPI_Finalize
/// @endcode
/// Programs that manage MPI themselves call mumps_serve_workers(comm) on ranks != 0 and
/// mumps_stop_workers(comm) on rank 0 once all its Mumps objects are gone.

// MPI's C API only: the deprecated C++ bindings (Open MPI's mpicxx.h, MPICH's) would need their
// own library (libmpi_cxx) and warn under -Wextra.
#ifndef OMPI_SKIP_MPICXX
/// Open MPI: leave out the C++ bindings (only MPI's C API is used).
#define OMPI_SKIP_MPICXX 1
#endif
#ifndef MPICH_SKIP_MPICXX
/// MPICH: leave out the C++ bindings (only MPI's C API is used).
#define MPICH_SKIP_MPICXX 1
#endif
#include <dmumps_c.h>
#include <mpi.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <fstream>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include "coneflow/core/error.hpp"
#include "coneflow/core/types.hpp"
#include "coneflow/linalg/nested_dissection.hpp"

namespace coneflow {
namespace detail {

/// What rank 0 asks the serving ranks to do; broadcast as {command, instance id}.
enum class MumpsCommand : int {
  Create = 1,     ///< JOB = -1 for a new instance
  Analyze = 2,    ///< JOB = 1
  Factorize = 3,  ///< JOB = 2
  Solve = 4,      ///< JOB = 3
  Destroy = 5,    ///< JOB = -2
  PeakMemory = 6, ///< gather every rank's memory (VmHWM, INFO(22))
  Stop = 7        ///< leave mumps_serve_workers
};

/// Broadcasts {command, id} from rank 0. Non-blocking with a sleeping wait on the serving ranks:
/// a rank blocked in MPI_Bcast spins at 100% of a core (Open MPI's busy polling), which would take
/// a core from rank 0's OpenMP threads during everything that is not MUMPS (assembly, the IPM's
/// vector work). Rank 0 waits the same way so both sides use the same (non-blocking) collective.
inline void mumps_broadcast_command(MPI_Comm comm, int message[2], bool sleep_while_waiting) {
  MPI_Request request;
  MPI_Ibcast(message, 2, MPI_INT, 0, comm, &request);
  if (!sleep_while_waiting) {
    MPI_Wait(&request, MPI_STATUS_IGNORE);
    return;
  }
  int done = 0;
  int pause_us = 1;
  while (true) {
    MPI_Test(&request, &done, MPI_STATUS_IGNORE);
    if (done) return;
    std::this_thread::sleep_for(std::chrono::microseconds(pause_us));
    // Back off to 1 ms: a command then waits at most ~1 ms, small against a factorisation.
    if (pause_us < 1000) pause_us *= 2;
  }
}

/// Peak resident set of this process in MB (VmHWM of /proc/self/status); -1 where unavailable.
inline double mumps_peak_resident_mb() {
  std::ifstream in("/proc/self/status");
  std::string key;
  while (in >> key) {
    if (key == "VmHWM:") {
      double kb = -1;
      in >> kb;
      return kb / 1024.0;
    }
    std::string rest;
    std::getline(in, rest);
  }
  return -1.0;
}

/// One rank's memory: its peak resident set (VmHWM) and what MUMPS's last factorisation used on it.
struct MumpsRankMemory {
  double peak_resident_mb = -1;  ///< VmHWM of the process [MB]; -1 where /proc is unavailable
  double factor_mb = 0;          ///< INFO(22): memory the last factorisation used on this rank [MB]
};

/// Every rank's MumpsRankMemory, gathered on rank 0 (collective); `factor_mb` is this rank's
/// INFO(22) of the instance concerned.
inline std::vector<MumpsRankMemory> mumps_gather_rank_memory(MPI_Comm comm, double factor_mb) {
  int size = 1, rank = 0;
  MPI_Comm_size(comm, &size);
  MPI_Comm_rank(comm, &rank);
  double mine[2] = {mumps_peak_resident_mb(), factor_mb};
  std::vector<double> all(rank == 0 ? 2 * static_cast<std::size_t>(size) : 2u, 0.0);
  MPI_Gather(mine, 2, MPI_DOUBLE, all.data(), 2, MPI_DOUBLE, 0, comm);
  std::vector<MumpsRankMemory> out;
  if (rank == 0)
    for (int r = 0; r < size; ++r) out.push_back({all[2 * r], all[2 * r + 1]});
  return out;
}

/// Sets up an instance the same way on every rank: SPD (SYM = 1), the host works (PAR = 1), and
/// MUMPS prints nothing (ICNTL(1..4): no error, diagnostic or global output streams, level 0).
inline void mumps_create(DMUMPS_STRUC_C& id, MPI_Comm comm) {
  std::memset(&id, 0, sizeof id);
  id.sym = 1;
  id.par = 1;
  id.comm_fortran = static_cast<MUMPS_INT>(MPI_Comm_c2f(comm));
  id.job = -1;
  dmumps_c(&id);
  id.icntl[0] = -1;
  id.icntl[1] = -1;
  id.icntl[2] = -1;
  id.icntl[3] = 0;
}

/// One collective MUMPS call with JOB = `job` (every rank of the instance's communicator).
inline void mumps_run(DMUMPS_STRUC_C& id, int job) {
  id.job = job;
  dmumps_c(&id);
}

}  // namespace detail

namespace backend {

/// The fill-reducing ordering backend::Mumps analyses with.
enum class MumpsOrdering {
  /// coneflow's nested dissection (linalg/nested_dissection.hpp, the Supernodal default),
  /// handed to MUMPS as a given order (ICNTL(7) = 1, PERM_IN). The default: Debian's MUMPS is
  /// built without METIS and SCOTCH, and its automatic choice (AMF, PORD) fills more on 3D
  /// patterns.
  NestedDissection,
  /// MUMPS's automatic choice among the orderings it was built with (ICNTL(7) = 7).
  Automatic
};

/// Serves rank 0's MUMPS calls on a rank != 0 of `comm` until rank 0 calls mumps_stop_workers
/// (or a MumpsSession on rank 0 ends). Errors that MUMPS reports (INFOG(1) < 0) are rank 0's to
/// raise: every rank gets the same INFOG, so the serving rank just waits for the next command.
inline void mumps_serve_workers(MPI_Comm comm = MPI_COMM_WORLD) {
  std::map<int, DMUMPS_STRUC_C> instances;
  while (true) {
    int message[2] = {0, 0};
    coneflow::detail::mumps_broadcast_command(comm, message, true);
    const auto command = static_cast<coneflow::detail::MumpsCommand>(message[0]);
    const int id = message[1];
    using coneflow::detail::MumpsCommand;
    using coneflow::detail::mumps_run;
    switch (command) {
      case MumpsCommand::Create: coneflow::detail::mumps_create(instances[id], comm); break;
      case MumpsCommand::Analyze: mumps_run(instances.at(id), 1); break;
      case MumpsCommand::Factorize: mumps_run(instances.at(id), 2); break;
      case MumpsCommand::Solve: mumps_run(instances.at(id), 3); break;
      case MumpsCommand::Destroy:
        mumps_run(instances.at(id), -2);
        instances.erase(id);
        break;
      case MumpsCommand::PeakMemory:
        coneflow::detail::mumps_gather_rank_memory(comm, instances.at(id).info[21]);
        break;
      case MumpsCommand::Stop:
        // Rank 0 destroyed its instances before (each destructor sent Destroy); any left here
        // would need a collective JOB = -2 that rank 0 no longer joins, so none is called.
        return;
      default:
        // A corrupted command is a programming error on rank 0; end rather than hang.
        return;
    }
  }
}

/// Ends mumps_serve_workers on every other rank of `comm`; call on rank 0, once, after its last
/// Mumps object is destroyed (MumpsSession's destructor does it).
inline void mumps_stop_workers(MPI_Comm comm = MPI_COMM_WORLD) {
  int message[2] = {static_cast<int>(coneflow::detail::MumpsCommand::Stop), 0};
  coneflow::detail::mumps_broadcast_command(comm, message, false);
}

/// MPI for a program that uses backend::Mumps: MPI_Init_thread (FUNNELED: only the main thread
/// calls MPI; OpenMP threads do not) unless MPI is initialised already, and at destruction on
/// rank 0 the stop command for the serving ranks, then MPI_Finalize if this object initialised
/// MPI. Rank 0 reaches the destructor also when main() is left by an exception, so a failure
/// there does not leave the other ranks waiting.
class MumpsSession {
 public:
  /// Initialises MPI on MPI_COMM_WORLD (argc, argv as main's).
  MumpsSession(int& argc, char**& argv) {
    int initialised = 0;
    MPI_Initialized(&initialised);
    if (!initialised) {
      int provided = 0;
      MPI_Init_thread(&argc, &argv, MPI_THREAD_FUNNELED, &provided);
      owns_mpi_ = true;
    }
    MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
    MPI_Comm_size(MPI_COMM_WORLD, &size_);
  }
  MumpsSession(const MumpsSession&) = delete;
  MumpsSession& operator=(const MumpsSession&) = delete;

  ~MumpsSession() {
    if (rank_ == 0 && !stopped_) mumps_stop_workers(MPI_COMM_WORLD);
    if (owns_mpi_) MPI_Finalize();
  }

  /// This process's rank in MPI_COMM_WORLD.
  int rank() const { return rank_; }
  /// The number of ranks (the K of mpirun -np K).
  int size() const { return size_; }
  /// Whether this is rank 0, the rank that runs coneflow.
  bool is_root() const { return rank_ == 0; }

  /// On a rank != 0: serves MUMPS's calls until rank 0's session ends; returns 0 (an exit code
  /// for main). On rank 0 an Error (rank 0 is the one that calls the backend).
  int serve() {
    if (rank_ == 0) throw Error("MumpsSession::serve: rank 0 runs coneflow, it does not serve");
    mumps_serve_workers(MPI_COMM_WORLD);
    return 0;
  }

  /// On rank 0: stops the serving ranks now (the destructor then does not). No Mumps object may
  /// be used afterwards.
  void stop_workers() {
    if (rank_ == 0 && !stopped_) mumps_stop_workers(MPI_COMM_WORLD);
    stopped_ = true;
  }

 private:
  int rank_ = 0, size_ = 1;
  bool owns_mpi_ = false, stopped_ = false;
};

/// LinearBackend (docs/concepts/linear_backend.md) over MUMPS, centralised mode: constructed,
/// called and destroyed on rank 0 only, while the other ranks of the communicator are in
/// mumps_serve_workers (with one rank, nothing else is needed). Takes the lower triangle
/// (diagonal included) of an SPD matrix in CSC form; hands it to MUMPS as 1-based coordinates
/// (SYM = 1, assembled, centralised on the host, ICNTL(5) = ICNTL(18) = 0), dense right-hand side
/// and solution on the host. Ordering: coneflow's nested dissection by default, or MUMPS's own
/// (set_ordering; ordering_used() says which ran).
///
/// Errors: a matrix that is not positive definite (a negative pivot, INFOG(12) > 0; a zero pivot,
/// INFOG(1) = -10; a non-positive one in the ScaLAPACK root, -40) makes factorize() return
/// false; every other INFOG(1) < 0 is a coneflow::Error naming the code, its meaning and the
/// remedy (e.g. ICNTL(14) for workspace too small). Such errors come back to every rank alike, so
/// the serving ranks stay in their loop and nothing hangs. Destroy every Mumps object before the
/// MumpsSession ends (the serving ranks leave their loop then).
class Mumps {
 public:
  static constexpr const char* name = "mumps";  ///< the backend in reports

  /// A MUMPS instance on `comm` (collective with the serving ranks: they create theirs too).
  explicit Mumps(MPI_Comm comm = MPI_COMM_WORLD) : comm_(comm) {
    int initialised = 0;
    MPI_Initialized(&initialised);
    if (!initialised)
      throw Error("backend::Mumps: MPI is not initialised (create a MumpsSession in main)");
    int rank = 0;
    MPI_Comm_rank(comm_, &rank);
    MPI_Comm_size(comm_, &ranks_);
    if (rank != 0)
      coneflow::detail::throw_invalid("backend::Mumps rank", rank,
                                      "0 (the other ranks call mumps_serve_workers)");
    id_number_ = next_id()++;
    command(coneflow::detail::MumpsCommand::Create);
    coneflow::detail::mumps_create(id_, comm_);
    check("initialisation");
  }
  Mumps(const Mumps&) = delete;
  Mumps& operator=(const Mumps&) = delete;

  ~Mumps() {
    command(coneflow::detail::MumpsCommand::Destroy);
    coneflow::detail::mumps_run(id_, -2);
  }

  /// Symbolic analysis (ordering, elimination tree, mapping of the fronts on the ranks): once per
  /// sparsity pattern. Stores the pattern's 1-based coordinates of the lower triangle.
  void analyze_pattern(const SparseMatrix& lower) {
    if (lower.rows() != lower.cols())
      coneflow::detail::throw_invalid("backend::Mumps matrix rows", lower.rows(),
                                      coneflow::detail::concat("equal to cols = ", lower.cols()));
    ok_ = false;
    analyzed_ = false;
    n_ = static_cast<Index>(lower.rows());
    outer_.assign(lower.outerIndexPtr(), lower.outerIndexPtr() + lower.outerSize() + 1);
    irn_.clear();
    jcn_.clear();
    for (Index j = 0; j < lower.outerSize(); ++j)
      for (SparseMatrix::InnerIterator it(lower, j); it; ++it)
        if (it.row() >= j) {
          irn_.push_back(static_cast<MUMPS_INT>(it.row() + 1));
          jcn_.push_back(static_cast<MUMPS_INT>(j + 1));
        }
    values_.assign(irn_.size(), 0.0);
    id_.n = static_cast<MUMPS_INT>(n_);
    id_.nnz = static_cast<MUMPS_INT8>(irn_.size());
    id_.irn = irn_.data();
    id_.jcn = jcn_.data();
    id_.a = values_.data();
    id_.icntl[4] = 0;   // ICNTL(5): assembled input
    if (ordering_ == MumpsOrdering::NestedDissection) {
      // PERM_IN(old) = 1-based position in the pivot order; the ordering gives perm[new] = old.
      const std::vector<Index> perm = NestedDissectionOrdering()(lower);
      perm_in_.assign(static_cast<std::size_t>(n_), 0);
      for (Index k = 0; k < n_; ++k)
        perm_in_[static_cast<std::size_t>(perm[static_cast<std::size_t>(k)])] =
            static_cast<MUMPS_INT>(k + 1);
      id_.perm_in = perm_in_.data();
      id_.icntl[6] = 1;  // ICNTL(7): the order given in PERM_IN
    } else {
      id_.perm_in = nullptr;
      id_.icntl[6] = 7;  // ICNTL(7): automatic choice
    }
    id_.icntl[17] = 0;  // ICNTL(18): matrix centralised on the host
    id_.icntl[19] = 0;  // ICNTL(20): dense right-hand side
    id_.icntl[20] = 0;  // ICNTL(21): solution centralised on the host
    if (memory_relaxation_ >= 0) id_.icntl[13] = memory_relaxation_;  // ICNTL(14)
    id_.icntl[22] = memory_limit_mb_;  // ICNTL(23): 0 = no limit
    command(coneflow::detail::MumpsCommand::Analyze);
    coneflow::detail::mumps_run(id_, 1);
    check("analysis");
    analyzed_ = true;
    // INFOG(20): estimated entries of the factors (negative: in millions); RINFOG(1): estimated
    // flops of the elimination. MUMPS's own counts, for its ordering.
    const MUMPS_INT e = id_.infog[19];
    nnz_l_ = e >= 0 ? static_cast<double>(e) : -1e6 * static_cast<double>(e);
    flops_ = id_.rinfog[0];
  }

  /// Numeric factorisation of a matrix with the analysed pattern (an Error otherwise); false if
  /// it is not positive definite.
  bool factorize(const SparseMatrix& lower) {
    if (!analyzed_) analyze_pattern(lower);
    if (static_cast<Index>(lower.rows()) != n_ ||
        lower.outerSize() + 1 != static_cast<Index>(outer_.size()) ||
        !std::equal(outer_.begin(), outer_.end(), lower.outerIndexPtr()))
      throw Error("backend::Mumps::factorize: the matrix's pattern differs from the analysed one "
                  "(call analyze_pattern for a new pattern)");
    std::size_t k = 0;
    for (Index j = 0; j < lower.outerSize(); ++j)
      for (SparseMatrix::InnerIterator it(lower, j); it; ++it)
        if (it.row() >= j) {
          if (k >= values_.size() || irn_[k] != it.row() + 1)
            throw Error("backend::Mumps::factorize: the matrix's pattern differs from the "
                        "analysed one (call analyze_pattern for a new pattern)");
          values_[k++] = it.value();
        }
    if (k != values_.size())
      throw Error("backend::Mumps::factorize: the matrix's pattern differs from the analysed one");
    ok_ = false;
    command(coneflow::detail::MumpsCommand::Factorize);
    coneflow::detail::mumps_run(id_, 2);
    const MUMPS_INT code = id_.infog[0];
    if (code == -10 || code == -40) return false;
    check("factorisation");
    // With SYM = 1 MUMPS factors L D L' without pivoting and does not stop at a negative pivot
    // outside the ScaLAPACK root (measured: an indefinite matrix "succeeds"); INFOG(12) counts
    // the negative pivots, so any is "not positive definite".
    if (id_.infog[11] > 0) return false;
    ok_ = true;
    return true;
  }

  /// Whether the last factorisation succeeded.
  bool ok() const { return ok_; }

  /// Overwrites rhs (size n) with the solution of A x = rhs; requires ok().
  void solve_in_place(Vector& rhs) const {
    if (!ok_) throw Error("backend::Mumps::solve_in_place: no successful factorisation");
    if (static_cast<Index>(rhs.size()) != n_)
      coneflow::detail::throw_invalid("backend::Mumps::solve_in_place rhs size", rhs.size(),
                                      coneflow::detail::concat("n = ", n_));
    id_.rhs = rhs.data();
    id_.nrhs = 1;
    id_.lrhs = static_cast<MUMPS_INT>(n_);
    command(coneflow::detail::MumpsCommand::Solve);
    coneflow::detail::mumps_run(id_, 3);
    id_.rhs = nullptr;
    check("solve");
  }

  /// Entries of the factors that MUMPS's analysis estimates (INFOG(20)).
  double nnz_l() const { return nnz_l_; }
  /// Floating-point operations of one elimination as MUMPS's analysis estimates (RINFOG(1)).
  double flops() const { return flops_; }
  /// Entries of the factors of the last factorisation (INFOG(29)); -1 before one.
  double factor_entries() const {
    if (!ok_) return -1.0;
    const MUMPS_INT e = id_.infog[28];
    return e >= 0 ? static_cast<double>(e) : -1e6 * static_cast<double>(e);
  }
  /// Memory of the last factorisation in MB: the largest on one rank (INFOG(21)) and the sum over
  /// the ranks (INFOG(22)), as MUMPS counts what it used.
  double factor_memory_max_mb() const { return static_cast<double>(id_.infog[20]); }
  /// See factor_memory_max_mb(): the sum over the ranks, INFOG(22) [MB].
  double factor_memory_total_mb() const { return static_cast<double>(id_.infog[21]); }
  /// The ordering the analysis used (INFOG(7)): 0 AMD, 1 given, 2 AMF, 3 SCOTCH, 4 PORD,
  /// 5 METIS, 6 QAMD.
  int ordering_used() const { return static_cast<int>(id_.infog[6]); }
  /// The number of ranks MUMPS runs on.
  int ranks() const { return ranks_; }

  /// Every rank's memory (index = rank): peak resident set (VmHWM) and INFO(22), what the last
  /// factorisation used there; gathered now (collective with the serving ranks).
  std::vector<coneflow::detail::MumpsRankMemory> memory_per_rank() const {
    command(coneflow::detail::MumpsCommand::PeakMemory);
    return coneflow::detail::mumps_gather_rank_memory(comm_, id_.info[21]);
  }

  /// The ordering of the next analysis (default MumpsOrdering::NestedDissection).
  void set_ordering(MumpsOrdering ordering) { ordering_ = ordering; }

  /// ICNTL(23): the most memory in MB MUMPS may allocate on one rank (0, the default: no limit).
  /// A factorisation that needs more fails with an Error (INFOG(1) = -19 or -9) instead of
  /// taking the node's memory. Takes effect at the next analysis.
  void set_memory_limit_mb(int mb) {
    if (mb < 0) coneflow::detail::throw_invalid("backend::Mumps memory limit [MB]", mb, ">= 0");
    memory_limit_mb_ = mb;
  }

  /// ICNTL(14): percentage by which MUMPS enlarges its estimated workspace (MUMPS's default when
  /// negative); the remedy for INFOG(1) = -8, -9, -17, -20. Takes effect at the next analysis.
  void set_memory_relaxation(int percent) { memory_relaxation_ = percent; }

 private:
  static int& next_id() {
    static int id = 0;
    return id;
  }

  void command(coneflow::detail::MumpsCommand c) const {
    int message[2] = {static_cast<int>(c), id_number_};
    coneflow::detail::mumps_broadcast_command(comm_, message, false);
  }

  /// Raises INFOG(1) < 0 as an Error naming the code, its meaning and the remedy.
  void check(const char* phase) const {
    const MUMPS_INT code = id_.infog[0], extra = id_.infog[1];
    if (code >= 0) return;
    const char* what = "see the MUMPS users' guide, section on error diagnostics";
    switch (code) {
      case -1: what = "an error on another rank (INFOG(2) is the rank)"; break;
      case -5: case -7: case -13:
        what = "out of memory: a workspace allocation failed (INFOG(2): the size asked; use more "
               "ranks or nodes with more memory)";
        break;
      case -6: what = "the matrix is structurally singular (INFOG(2): its structural rank)"; break;
      case -8:
        what = "the integer workspace is too small: raise ICNTL(14) (set_memory_relaxation)";
        break;
      case -9:
        what = "the real workspace is too small: raise ICNTL(14) (set_memory_relaxation)";
        break;
      case -11: what = "the real workspace for the solution is too small: raise ICNTL(14)"; break;
      case -16: what = "N is out of range (INFOG(2): N)"; break;
      case -19:
        what = "the memory limit per rank (ICNTL(23), set_memory_limit_mb) is too small: raise it "
               "or use more ranks";
        break;
      case -17: case -20:
        what = "an internal communication buffer is too small: raise ICNTL(14) "
               "(set_memory_relaxation)";
        break;
      default: break;
    }
    throw Error(coneflow::detail::concat("backend::Mumps ", phase, ": MUMPS INFOG(1) = ", code,
                                         ", INFOG(2) = ", extra, ": ", what));
  }

  MPI_Comm comm_;
  int ranks_ = 1;
  int id_number_ = 0;
  mutable DMUMPS_STRUC_C id_;
  Index n_ = 0;
  std::vector<SparseMatrix::StorageIndex> outer_;
  std::vector<MUMPS_INT> irn_, jcn_, perm_in_;
  MumpsOrdering ordering_ = MumpsOrdering::NestedDissection;
  std::vector<double> values_;
  bool analyzed_ = false;
  bool ok_ = false;
  int memory_relaxation_ = -1;
  int memory_limit_mb_ = 0;
  double nnz_l_ = 0.0, flops_ = 0.0;
};

}  // namespace backend
}  // namespace coneflow
