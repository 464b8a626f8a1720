# The MUMPS backend's tests: one executable with its own MPI-aware doctest main, run by CTest under
# the MPI launcher on 1 and 2 ranks. Where MUMPS or MPI is absent the tests still exist and report
# themselves skipped, so a missing dependency is visible in every CTest summary.
if(NOT CONEFLOW_HAVE_MUMPS OR NOT MPIEXEC_EXECUTABLE)
  message(STATUS "coneflow: MUMPS or MPI not found: tests/mumps skipped "
                 "(Debian: apt-get install libmumps-dev libopenmpi-dev openmpi-bin)")
  foreach(ranks 1 2)
    add_test(NAME mumps_np${ranks} COMMAND ${CMAKE_COMMAND} -E echo
             "skipped: coneflow was configured without MUMPS and MPI")
    set_tests_properties(mumps_np${ranks} PROPERTIES LABELS "unit;mumps"
                         SKIP_REGULAR_EXPRESSION "skipped: ")
  endforeach()
  return()
endif()

add_executable(test_mumps mumps.test.cpp)
target_include_directories(test_mumps PRIVATE ${DOCTEST_INCLUDE_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/..)
coneflow_program(test_mumps)
target_link_libraries(test_mumps PRIVATE coneflow_mumps)
foreach(ranks 1 2)
  add_test(NAME mumps_np${ranks}
           COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} ${ranks} ${MPIEXEC_PREFLAGS}
                   $<TARGET_FILE:test_mumps> ${MPIEXEC_POSTFLAGS})
  # Open MPI refuses to run as root and to put more ranks than cores without these (CI runs as
  # root in a container; 2 ranks on a 1-core runner); other MPIs ignore them. Passive OpenMP
  # waiting as for every test program (tests/CMakeLists.txt).
  set_tests_properties(mumps_np${ranks} PROPERTIES LABELS "unit;mumps" TIMEOUT 300
    PROCESSORS ${ranks}
    ENVIRONMENT "OMP_WAIT_POLICY=PASSIVE;OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1;OMPI_MCA_rmaps_base_oversubscribe=1")
endforeach()
