// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Dense-kernel policies of backend::BasicSupernodal: Eigen's own kernels (compiled for the
/// instruction set of the build: SSE2 on baseline x86-64, AVX2/AVX-512 with -march=native) or
/// the process's BLAS/LAPACK (dsyrk, dtrsm, dpotrf), resolved at run time so that an optimised
/// BLAS (OpenBLAS, MKL: run-time CPU dispatch) speeds up a portable binary.

#include <string>

#if defined(__has_include)
#if __has_include(<dlfcn.h>)
#include <dlfcn.h>
#define CONEFLOW_DETAIL_HAVE_DLFCN 1
#endif
#endif

namespace coneflow {

/// Kernel policy: Eigen's dense LL', triangular solve and rank update (the default). Large
/// kernels are split over OpenMP threads (BasicSupernodal::set_parallel_threshold).
struct EigenKernels {
  static constexpr const char* name = "eigen";  ///< the kernels in reports
};

/// Kernel policy: the BLAS/LAPACK routines dsyrk, dtrsm and dpotrf of the running process.
/// They are looked up with dlsym in the already loaded libraries (e.g. the BLAS that CHOLMOD
/// pulls in), then in libblas.so.3 / liblapack.so.3 (Debian's update-alternatives names, the
/// reference BLAS or OpenBLAS/MKL as installed). Only worth it with an optimised BLAS: the
/// reference BLAS is several times slower than EigenKernels. The BLAS threads itself
/// (OPENBLAS_NUM_THREADS), so no OpenMP splitting is done on top.
struct BlasKernels {
  static constexpr const char* name = "blas";  ///< the kernels in reports
};

namespace detail {

/// Fortran BLAS/LAPACK entry points (hidden string lengths omitted: every string is one char).
struct BlasApi {
  using Dsyrk = void (*)(const char*, const char*, const int*, const int*, const double*,
                         const double*, const int*, const double*, double*, const int*);
  using Dtrsm = void (*)(const char*, const char*, const char*, const char*, const int*,
                         const int*, const double*, const double*, const int*, double*,
                         const int*);
  using Dpotrf = void (*)(const char*, const int*, double*, const int*, int*);
  Dsyrk dsyrk = nullptr;
  Dtrsm dtrsm = nullptr;
  Dpotrf dpotrf = nullptr;
  /// Where the routines were found ("process", "libblas.so.3 + liblapack.so.3") or why not.
  std::string source;
  bool ok() const { return dsyrk && dtrsm && dpotrf; }
};

/// The process-wide BLAS/LAPACK entry points, resolved once (thread-safe static).
inline const BlasApi& blas_api() {
  static const BlasApi api = [] {
    BlasApi a;
#ifdef CONEFLOW_DETAIL_HAVE_DLFCN
    auto find = [&](void* handle) {
      if (!a.dsyrk) a.dsyrk = reinterpret_cast<BlasApi::Dsyrk>(dlsym(handle, "dsyrk_"));
      if (!a.dtrsm) a.dtrsm = reinterpret_cast<BlasApi::Dtrsm>(dlsym(handle, "dtrsm_"));
      if (!a.dpotrf) a.dpotrf = reinterpret_cast<BlasApi::Dpotrf>(dlsym(handle, "dpotrf_"));
    };
    find(RTLD_DEFAULT);
    a.source = "process";
    if (!a.ok()) {
      // Kept open for the life of the process (the pointers must stay valid).
      if (void* h = dlopen("libblas.so.3", RTLD_NOW | RTLD_GLOBAL)) find(h);
      if (void* h = dlopen("liblapack.so.3", RTLD_NOW | RTLD_GLOBAL)) find(h);
      a.source = "libblas.so.3 + liblapack.so.3";
    }
    if (!a.ok()) a.source = "not found (dsyrk_, dtrsm_, dpotrf_ in the process, libblas.so.3, liblapack.so.3)";
#else
    a.source = "not available (no dlfcn.h)";
#endif
    return a;
  }();
  return api;
}

}  // namespace detail
}  // namespace coneflow
