# cmake -P driver of the consumer CTests: (package) install coneflow from CONEFLOW_BINARY_DIR to a
# scratch prefix, then configure, build and run tests/consumer against it; (subdirectory) the
# same with add_subdirectory() of the source tree. Any failing step fails the test.
#   -DMODE=package|subdirectory -DCONEFLOW_SOURCE_DIR= -DCONEFLOW_BINARY_DIR= -DWORK_DIR=
#   [-DWITH_CHOLMOD=ON] [-DCXX_COMPILER=] [-DCOMPILER_LAUNCHER=] [-DGENERATOR=]
foreach(var MODE CONEFLOW_SOURCE_DIR WORK_DIR)
  if(NOT DEFINED ${var})
    message(FATAL_ERROR "run_consumer.cmake needs -D${var}=...")
  endif()
endforeach()

function(run)
  string(REPLACE ";" " " shown "${ARGN}")
  message(STATUS "consumer: ${shown}")
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "consumer: step failed (${rc}): ${shown}")
  endif()
endfunction()

file(REMOVE_RECURSE ${WORK_DIR})
set(args -S ${CONEFLOW_SOURCE_DIR}/tests/consumer -B ${WORK_DIR}/build
         -DCMAKE_BUILD_TYPE=Release -DCONSUMER_MODE=${MODE}
         -DCMAKE_FIND_USE_PACKAGE_REGISTRY=OFF)
if(GENERATOR)
  list(APPEND args -G ${GENERATOR})
endif()
if(CXX_COMPILER)
  list(APPEND args -DCMAKE_CXX_COMPILER=${CXX_COMPILER})
endif()
if(COMPILER_LAUNCHER)
  list(APPEND args -DCMAKE_CXX_COMPILER_LAUNCHER=${COMPILER_LAUNCHER})
endif()
if(WITH_CHOLMOD)
  list(APPEND args -DCONSUMER_WITH_CHOLMOD=ON)
endif()

if(MODE STREQUAL "package")
  if(NOT DEFINED CONEFLOW_BINARY_DIR)
    message(FATAL_ERROR "MODE=package needs -DCONEFLOW_BINARY_DIR=<configured coneflow build>")
  endif()
  set(prefix ${WORK_DIR}/prefix)
  run(${CMAKE_COMMAND} --install ${CONEFLOW_BINARY_DIR} --prefix ${prefix})
  list(APPEND args -DCMAKE_PREFIX_PATH=${prefix} -DCONSUMER_EXPECT_PREFIX=${prefix}
                   -DCONSUMER_UMBRELLA=ON)
elseif(MODE STREQUAL "subdirectory")
  list(APPEND args -DCONEFLOW_SOURCE_DIR=${CONEFLOW_SOURCE_DIR})
else()
  message(FATAL_ERROR "MODE = ${MODE}: allowed are package, subdirectory")
endif()

run(${CMAKE_COMMAND} ${args})
run(${CMAKE_COMMAND} --build ${WORK_DIR}/build)
run(${WORK_DIR}/build/consumer)
run(${WORK_DIR}/build/consumer_fem)
if(MODE STREQUAL "package")
  run(${WORK_DIR}/build/consumer_umbrella)
endif()
