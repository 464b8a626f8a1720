# Locates MUMPS (double precision, the MPI build) and MPI's C API, and defines the imported target
# coneflow_deps::mumps.
#
# Used twice, like coneflow_find_cholmod.cmake: by the top-level CMakeLists.txt at build time and
# by the installed coneflowConfig.cmake at consumer time, so the exported coneflow::mumps target
# links target names, not absolute paths of the build machine.
#
# MUMPS ships no CMake package on Debian 12 (libmumps-dev 5.5): dmumps_c.h is found in the
# include path and libdmumps next to its libmumps_common and libpord. The sequential MUMPS
# (libmumps-seq-dev, headers in include/mumps_seq) is not what this looks for: its fake mpi.h
# would shadow the real one. Sets CONEFLOW_MUMPS_FOUND (TRUE/FALSE).

set(CONEFLOW_MUMPS_FOUND FALSE)
if(TARGET coneflow_deps::mumps)
  set(CONEFLOW_MUMPS_FOUND TRUE)
  return()
endif()

# MPI's C API used from C++ (the CXX component; coneflow enables no C language). Its deprecated
# C++ bindings are not wanted (backends/mumps.hpp defines OMPI_SKIP_MPICXX too).
set(MPI_CXX_SKIP_MPICXX TRUE)
find_package(MPI QUIET COMPONENTS CXX)
find_path(CONEFLOW_MUMPS_INCLUDE_DIR dmumps_c.h)
find_library(CONEFLOW_DMUMPS_LIBRARY dmumps)
find_library(CONEFLOW_MUMPS_COMMON_LIBRARY mumps_common)
find_library(CONEFLOW_PORD_LIBRARY pord)
mark_as_advanced(CONEFLOW_MUMPS_INCLUDE_DIR CONEFLOW_DMUMPS_LIBRARY CONEFLOW_MUMPS_COMMON_LIBRARY
                 CONEFLOW_PORD_LIBRARY)
if(MPI_CXX_FOUND AND CONEFLOW_MUMPS_INCLUDE_DIR AND CONEFLOW_DMUMPS_LIBRARY)
  add_library(coneflow_deps::mumps INTERFACE IMPORTED)
  set(_coneflow_mumps_libs ${CONEFLOW_DMUMPS_LIBRARY})
  foreach(lib CONEFLOW_MUMPS_COMMON_LIBRARY CONEFLOW_PORD_LIBRARY)
    if(${lib})
      list(APPEND _coneflow_mumps_libs ${${lib}})
    endif()
  endforeach()
  list(APPEND _coneflow_mumps_libs MPI::MPI_CXX)
  set_target_properties(coneflow_deps::mumps PROPERTIES
    INTERFACE_INCLUDE_DIRECTORIES "${CONEFLOW_MUMPS_INCLUDE_DIR}"
    INTERFACE_LINK_LIBRARIES "${_coneflow_mumps_libs}")
  unset(_coneflow_mumps_libs)
  set(CONEFLOW_MUMPS_FOUND TRUE)
endif()
