cmake_minimum_required(VERSION 3.16)
# Licence: GPL-3.0-or-later (LICENSE), as CGAL's triangulation, alpha-shape and meshing packages.
project(coneflow VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "Header-only 3D particle finite element method for soil flow (GPL-3.0-or-later)")

# Top level or pulled in by add_subdirectory(): a consumer gets the library only, by default.
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(CONEFLOW_TOP_LEVEL ON)
else()
  set(CONEFLOW_TOP_LEVEL OFF)
endif()

option(CONEFLOW_BUILD_TESTS "Build the doctest suite" ${CONEFLOW_TOP_LEVEL})
option(CONEFLOW_BUILD_EXAMPLES "Build the examples" ${CONEFLOW_TOP_LEVEL})
option(CONEFLOW_BUILD_BENCHMARKS "Build the bench/ programs" ${CONEFLOW_TOP_LEVEL})
option(CONEFLOW_BUILD_APPS "Build apps/coneflow-run (needs nlohmann-json)" ${CONEFLOW_TOP_LEVEL})
# A developer check (about 75 translation units, a large part of a fresh build): off for users,
# on in CI (.ci/run).
option(CONEFLOW_HEADER_CHECK "Compile every public header on its own (target header_self_containment)"
       OFF)
option(CONEFLOW_TEST_SINGLE_INCLUDE
       "Also build test executables against single_include/ (areas in CONEFLOW_SINGLE_INCLUDE_AREAS)"
       OFF)
option(CONEFLOW_UNITY_TESTS "Compile each test area as one translation unit (CMake unity build)"
       ON)
set(CONEFLOW_SINGLE_INCLUDE_AREAS "conic" CACHE STRING
    "Test areas rebuilt against the amalgamated header when CONEFLOW_TEST_SINGLE_INCLUDE is ON")
option(CONEFLOW_SANITIZE "Build tests, examples and bench with AddressSanitizer and UBSan" OFF)
option(CONEFLOW_INSTALL "Generate the install rules and the package config" ${CONEFLOW_TOP_LEVEL})
# Off by default so test/CI binaries run on any x86-64; the library target never carries it (a
# header-only library is compiled by its users. backend::Supernodal's big products pick their
# AVX2/AVX-512 kernels at run time anyway (SimdKernels); -march=native vectorises the rest (Eigen's
# small kernels, solves, vector arithmetic); see docs/concepts/linear_backend.md. ON compiles our
# tests, examples and bench/ for this machine.
option(CONEFLOW_NATIVE "Compile tests, examples and bench/ with -march=native (not portable)" OFF)

if(CONEFLOW_TOP_LEVEL AND NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
# CGAL warns loudly on an empty build type; we set one above.
set(CGAL_DO_NOT_WARN_ABOUT_CMAKE_BUILD_TYPE TRUE)

if(CONEFLOW_TOP_LEVEL AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  find_program(CCACHE_PROGRAM ccache)
  if(CCACHE_PROGRAM)
    set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
  endif()
endif()

include(GNUInstallDirs)
list(APPEND CMAKE_MODULE_PATH ${PROJECT_SOURCE_DIR}/cmake)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(CGAL QUIET)
find_package(OpenMP QUIET)
set(CONEFLOW_WITH_CGAL ${CGAL_FOUND})
set(CONEFLOW_WITH_OPENMP ${OpenMP_CXX_FOUND})

# The library: headers only. CGAL and OpenMP are optional and linked at build time here; the
# installed package config finds them again on the consumer's machine (see cmake/).
add_library(coneflow INTERFACE)
add_library(coneflow::coneflow ALIAS coneflow)
target_include_directories(coneflow INTERFACE
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(coneflow INTERFACE cxx_std_17)
target_link_libraries(coneflow INTERFACE Eigen3::Eigen)
if(CGAL_FOUND)
  target_link_libraries(coneflow INTERFACE $<BUILD_INTERFACE:CGAL::CGAL>)
endif()
if(OpenMP_CXX_FOUND)
  target_link_libraries(coneflow INTERFACE $<BUILD_INTERFACE:OpenMP::OpenMP_CXX>)
endif()

# The external CHOLMOD backend: a separate target so the core never depends on SuiteSparse.
include(coneflow_find_cholmod)
set(CONEFLOW_HAVE_CHOLMOD ${CONEFLOW_CHOLMOD_FOUND})
if(CONEFLOW_HAVE_CHOLMOD)
  add_library(coneflow_cholmod INTERFACE)
  add_library(coneflow::cholmod ALIAS coneflow_cholmod)
  set_target_properties(coneflow_cholmod PROPERTIES EXPORT_NAME cholmod)
  target_link_libraries(coneflow_cholmod INTERFACE coneflow coneflow_deps::cholmod)
  target_compile_definitions(coneflow_cholmod INTERFACE CONEFLOW_HAVE_CHOLMOD=1)
endif()

# The external MUMPS backend (MPI): a separate target, like CHOLMOD's, so the core never depends
# on MPI. Only programs that include backends/mumps.hpp link it (not coneflow_program).
include(coneflow_find_mumps)
set(CONEFLOW_HAVE_MUMPS ${CONEFLOW_MUMPS_FOUND})
if(CONEFLOW_HAVE_MUMPS)
  add_library(coneflow_mumps INTERFACE)
  add_library(coneflow::mumps ALIAS coneflow_mumps)
  set_target_properties(coneflow_mumps PROPERTIES EXPORT_NAME mumps)
  target_link_libraries(coneflow_mumps INTERFACE coneflow coneflow_deps::mumps)
  target_compile_definitions(coneflow_mumps INTERFACE CONEFLOW_HAVE_MUMPS=1)
endif()
message(STATUS "coneflow: CGAL ${CGAL_FOUND}, OpenMP ${OpenMP_CXX_FOUND}, "
               "CHOLMOD ${CONEFLOW_HAVE_CHOLMOD}, MUMPS+MPI ${CONEFLOW_HAVE_MUMPS}")

# Warnings for our own programs (not exported to users).
add_library(coneflow_warnings INTERFACE)
target_compile_options(coneflow_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow)

# Sanitizers for our own programs (tests, examples, bench), never for users.
add_library(coneflow_sanitize INTERFACE)
if(CONEFLOW_SANITIZE)
  target_compile_options(coneflow_sanitize INTERFACE
    -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_link_options(coneflow_sanitize INTERFACE -fsanitize=address,undefined)
endif()

# Links one of our programs to the library, its warnings, sanitizers and (if found) CHOLMOD.
# `library` is the header target to compile against (coneflow, or coneflow_single_include).
function(coneflow_program target)
  cmake_parse_arguments(ARG "" "LIBRARY" "" ${ARGN})
  if(NOT ARG_LIBRARY)
    set(ARG_LIBRARY coneflow)
  endif()
  target_link_libraries(${target} PRIVATE ${ARG_LIBRARY} coneflow_warnings coneflow_sanitize)
  if(CONEFLOW_NATIVE)
    target_compile_options(${target} PRIVATE -march=native)
  endif()
  if(CONEFLOW_HAVE_CHOLMOD)
    target_link_libraries(${target} PRIVATE coneflow_deps::cholmod)
    target_compile_definitions(${target} PRIVATE CONEFLOW_HAVE_CHOLMOD=1)
  endif()
endfunction()

if(CONEFLOW_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(CONEFLOW_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
if(CONEFLOW_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
if(CONEFLOW_BUILD_APPS)
  add_subdirectory(apps)
endif()

# Regenerate the umbrella header and the amalgamation by hand: `cmake --build B --target amalgamate`.
if(CONEFLOW_TOP_LEVEL)
  find_program(CONEFLOW_PYTHON_EXE NAMES python3 python)
  if(CONEFLOW_PYTHON_EXE)
    add_custom_target(amalgamate
      COMMAND ${CONEFLOW_PYTHON_EXE} ${PROJECT_SOURCE_DIR}/tools/update_umbrella.py
      COMMAND ${CONEFLOW_PYTHON_EXE} ${PROJECT_SOURCE_DIR}/tools/amalgamate.py
      WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
      COMMENT "Regenerating include/coneflow/coneflow.hpp and single_include/"
      VERBATIM)
  endif()
endif()

if(CONEFLOW_INSTALL)
  include(CMakePackageConfigHelpers)
  set(CONEFLOW_CMAKE_DIR ${CMAKE_INSTALL_DATADIR}/cmake/coneflow)
  install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
          FILES_MATCHING PATTERN "*.hpp" PATTERN "*.h")
  install(FILES LICENSE README.md DESTINATION ${CMAKE_INSTALL_DOCDIR})
  set(exported coneflow)
  if(CONEFLOW_HAVE_CHOLMOD)
    list(APPEND exported coneflow_cholmod)
    set(CONEFLOW_HAVE_CHOLMOD_BOOL TRUE)
  else()
    set(CONEFLOW_HAVE_CHOLMOD_BOOL FALSE)
  endif()
  if(CONEFLOW_HAVE_MUMPS)
    list(APPEND exported coneflow_mumps)
    set(CONEFLOW_HAVE_MUMPS_BOOL TRUE)
  else()
    set(CONEFLOW_HAVE_MUMPS_BOOL FALSE)
  endif()
  if(NOT CONEFLOW_WITH_CGAL)
    set(CONEFLOW_WITH_CGAL FALSE)
  endif()
  if(NOT CONEFLOW_WITH_OPENMP)
    set(CONEFLOW_WITH_OPENMP FALSE)
  endif()
  install(TARGETS ${exported} EXPORT coneflowTargets)
  install(EXPORT coneflowTargets NAMESPACE coneflow:: DESTINATION ${CONEFLOW_CMAKE_DIR})
  configure_package_config_file(cmake/coneflowConfig.cmake.in
    ${PROJECT_BINARY_DIR}/coneflowConfig.cmake INSTALL_DESTINATION ${CONEFLOW_CMAKE_DIR})
  # Header-only and built for one compiler ABI at a time: any architecture may use it.
  write_basic_package_version_file(${PROJECT_BINARY_DIR}/coneflowConfigVersion.cmake
    COMPATIBILITY SameMinorVersion ARCH_INDEPENDENT)
  install(FILES ${PROJECT_BINARY_DIR}/coneflowConfig.cmake
                ${PROJECT_BINARY_DIR}/coneflowConfigVersion.cmake
                cmake/coneflow_find_cholmod.cmake
                cmake/coneflow_find_mumps.cmake
          DESTINATION ${CONEFLOW_CMAKE_DIR})
endif()
