# coneflow-run: a PFEM Simulation described in JSON (apps/coneflow_run.cpp), and
# first_simulation, the C++ program of docs/getting-started.md. nlohmann/json (Debian:
# nlohmann-json3-dev) is coneflow-run's dependency only, never the library's.
#
# coneflow-run is built and its six CTests pass (2 steps of each scenario in 0.35-0.67 s; the
# three malformed files stop with the key's path); first_simulation builds warning-free and runs
# (2 steps of 48 tetrahedra, every step optimal).
option(CONEFLOW_APPS_FIRST_SIMULATION "Build apps/first_simulation" ON)
find_package(nlohmann_json 3 QUIET)
if(NOT nlohmann_json_FOUND)
  message(STATUS "coneflow: nlohmann_json not found, coneflow-run not built "
                 "(Debian: apt-get install nlohmann-json3-dev, or tools/install_deps)")
  return()
endif()

# One Simulation type per yield model, spread over five translation units (apps/scenario.hpp).
add_executable(coneflow-run coneflow_run.cpp run_drucker_prager.cpp run_mohr_coulomb.cpp
               run_von_mises.cpp run_bingham.cpp)
coneflow_program(coneflow-run)
target_include_directories(coneflow-run PRIVATE ${PROJECT_SOURCE_DIR}/examples
                           ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(coneflow-run PRIVATE nlohmann_json::nlohmann_json)
if(CONEFLOW_INSTALL)
  install(TARGETS coneflow-run RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()

if(CONEFLOW_APPS_FIRST_SIMULATION)
  add_executable(first_simulation first_simulation.cpp)
  coneflow_program(first_simulation)
endif()

# Every examples/scenarios/*.json runs a few steps at its own (small) size; every
# examples/scenarios/malformed/<name>.json must fail with exit code 1 and a message naming the
# key written in its "expect_error" file examples/scenarios/malformed/<name>.expect.
if(CONEFLOW_BUILD_TESTS)
  file(GLOB scenarios CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/examples/scenarios/*.json)
  foreach(scenario ${scenarios})
    get_filename_component(name ${scenario} NAME_WE)
    add_test(NAME scenario_${name}
             COMMAND coneflow-run ${scenario} --max-steps 2 --quiet
                     --out ${CMAKE_CURRENT_BINARY_DIR}/scenario_${name})
    set_tests_properties(scenario_${name} PROPERTIES LABELS "example" TIMEOUT 900
                         ENVIRONMENT "OMP_WAIT_POLICY=PASSIVE")
  endforeach()
  file(GLOB malformed CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/examples/scenarios/malformed/*.json)
  foreach(scenario ${malformed})
    get_filename_component(name ${scenario} NAME_WE)
    get_filename_component(folder ${scenario} DIRECTORY)
    file(STRINGS ${folder}/${name}.expect expected LIMIT_COUNT 1)
    add_test(NAME scenario_malformed_${name}
             COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:coneflow-run> -DEXPECTED=1
                     "-DSTDERR_REGEX=${expected}"
                     -P ${PROJECT_SOURCE_DIR}/examples/run_expecting_exit.cmake -- ${scenario}
                     --out ${CMAKE_CURRENT_BINARY_DIR}/scenario_malformed_${name})
    set_tests_properties(scenario_malformed_${name} PROPERTIES LABELS "example")
  endforeach()
  # Command-line misuse: exit code 2, the message naming the argument, and the usage line.
  set(misuse_no_scenario "SCENARIO.json = .missing. is invalid.*usage: coneflow-run" --quiet)
  set(misuse_unknown "argument = --bogus is invalid.*usage: coneflow-run" x.json --bogus)
  set(misuse_steps "--max-steps = '-1' is invalid.*usage: coneflow-run" x.json --max-steps -1)
  set(misuse_two "scenario = b.json is invalid: one scenario file only.*usage: coneflow-run" a.json b.json)
  foreach(misuse misuse_no_scenario misuse_unknown misuse_steps misuse_two)
    list(GET ${misuse} 0 regex)
    list(SUBLIST ${misuse} 1 -1 arguments)
    add_test(NAME coneflow_run_${misuse}
             COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:coneflow-run> -DEXPECTED=2
                     "-DSTDERR_REGEX=${regex}"
                     -P ${PROJECT_SOURCE_DIR}/examples/run_expecting_exit.cmake -- ${arguments})
    set_tests_properties(coneflow_run_${misuse} PROPERTIES LABELS "example")
  endforeach()
  if(CONEFLOW_APPS_FIRST_SIMULATION)
    add_test(NAME first_simulation_bad_steps
             COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:first_simulation> -DEXPECTED=2
                     "-DSTDERR_REGEX=STEPS = 'ten' is invalid: a whole number >= 1.*usage: first_simulation"
                     -P ${PROJECT_SOURCE_DIR}/examples/run_expecting_exit.cmake -- ten)
    set_tests_properties(first_simulation_bad_steps PROPERTIES LABELS "example")
    add_test(NAME first_simulation COMMAND first_simulation 2 ${CMAKE_CURRENT_BINARY_DIR}/first_ctest)
    set_tests_properties(first_simulation PROPERTIES LABELS "example" TIMEOUT 900
                         ENVIRONMENT "OMP_WAIT_POLICY=PASSIVE")
  endif()
endif()
