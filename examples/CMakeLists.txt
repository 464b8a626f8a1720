# Every examples/<name>.cpp is one program. examples/support/*.hpp: helpers shared by the examples
# and bench/ (not part of the library), included as "support/<name>.hpp".
#
# An example also runs as CTest(s) when examples/<name>.args exists: each non-empty line that does
# not start with '#' is one test, example_<name>[_<k>], run from the repository root with those
# arguments (keep them small: the unit suite must stay fast); a file with no such line means one
# run without arguments. A test fails on a non-zero exit code. "@OUT@" in a line is replaced by
# this directory's build directory (for examples that write output files).
#
# A line may start with directives for a run that must fail in a given way (command-line misuse,
# a solver without a verdict): "@exit=N" (the test passes only on exit code N) and optionally
# "@stderr=REGEX" (quote it if it holds spaces), e.g.
#   @exit=2 "@stderr=usage: cbf_solve" --no-such-option
file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
foreach(source ${sources})
  get_filename_component(name ${source} NAME_WE)
  add_executable(${name} ${source})
  coneflow_program(${name})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})

  set(args_file ${CMAKE_CURRENT_SOURCE_DIR}/${name}.args)
  if(CONEFLOW_BUILD_TESTS AND EXISTS ${args_file})
    set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${args_file})
    file(STRINGS ${args_file} lines)
    set(runs "")
    foreach(line ${lines})
      string(STRIP "${line}" line)
      if(line STREQUAL "" OR line MATCHES "^#")
        continue()
      endif()
      string(REPLACE "@OUT@" "${CMAKE_CURRENT_BINARY_DIR}" line "${line}")
      list(APPEND runs "${line}")
    endforeach()
    list(LENGTH runs count)
    if(count EQUAL 0)
      set(runs "<none>")
      set(count 1)
    endif()
    set(k 0)
    foreach(line ${runs})
      set(argv "")
      if(NOT line STREQUAL "<none>")
        separate_arguments(argv UNIX_COMMAND "${line}")
      endif()
      set(expected_exit "")
      set(stderr_regex "")
      while(argv)
        list(GET argv 0 first)
        if(first MATCHES "^@exit=([0-9]+)$")
          set(expected_exit ${CMAKE_MATCH_1})
        elseif(first MATCHES "^@stderr=(.*)$")
          set(stderr_regex "${CMAKE_MATCH_1}")
        else()
          break()
        endif()
        list(REMOVE_AT argv 0)
      endwhile()
      if(count EQUAL 1)
        set(test_name example_${name})
      else()
        set(test_name example_${name}_${k})
      endif()
      if(expected_exit STREQUAL "")
        add_test(NAME ${test_name} COMMAND ${name} ${argv} WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
      else()
        add_test(NAME ${test_name}
                 COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:${name}>
                         -DEXPECTED=${expected_exit} "-DSTDERR_REGEX=${stderr_regex}"
                         -P ${CMAKE_CURRENT_SOURCE_DIR}/run_expecting_exit.cmake -- ${argv}
                 WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
      endif()
      set_tests_properties(${test_name} PROPERTIES LABELS "example")
      math(EXPR k "${k} + 1")
    endforeach()
  endif()
endforeach()
