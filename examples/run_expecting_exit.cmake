# Runs one example and passes only if it exits with the expected code and, if given, its stderr
# matches a regular expression (examples/CMakeLists.txt: lines of examples/<name>.args that
# start with @exit=N). CTest alone can only expect "zero" or "any non-zero" (WILL_FAIL), which
# cannot tell a usage error (2) from a crash or a solver without a verdict (3).
#   cmake -DPROGRAM=<exe> -DEXPECTED=<code> [-DSTDERR_REGEX=<regex>] -P this -- <arguments>
# (the program's arguments come after "--", one by one, so none is split or reinterpreted).
if(NOT DEFINED PROGRAM OR NOT DEFINED EXPECTED)
  message(FATAL_ERROR "run_expecting_exit.cmake needs -DPROGRAM and -DEXPECTED")
endif()
set(args "")
set(after_separator OFF)
math(EXPR last "${CMAKE_ARGC} - 1")
foreach(i RANGE ${last})
  if(after_separator)
    list(APPEND args "${CMAKE_ARGV${i}}")
  elseif(CMAKE_ARGV${i} STREQUAL "--")
    set(after_separator ON)
  endif()
endforeach()
execute_process(COMMAND ${PROGRAM} ${args}
                RESULT_VARIABLE code OUTPUT_VARIABLE out ERROR_VARIABLE err)
message("${out}")
message("${err}")
if(NOT code STREQUAL "${EXPECTED}")
  message(FATAL_ERROR "${PROGRAM} exited with '${code}', expected ${EXPECTED}")
endif()
if(DEFINED STDERR_REGEX AND NOT STDERR_REGEX STREQUAL "" AND NOT err MATCHES "${STDERR_REGEX}")
  message(FATAL_ERROR "the standard error of ${PROGRAM} does not match '${STDERR_REGEX}'")
endif()
