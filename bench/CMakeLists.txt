# Every bench/<name>.cpp is one program; none runs as a test. Shared set-ups (the soil column)
# come from examples/support/*.hpp, included as "support/<name>.hpp".
file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
foreach(source ${sources})
  get_filename_component(name ${source} NAME_WE)
  add_executable(bench_${name} ${source})
  set_target_properties(bench_${name} PROPERTIES OUTPUT_NAME ${name})
  coneflow_program(bench_${name})
  target_include_directories(bench_${name} PRIVATE ${PROJECT_SOURCE_DIR}/examples)
  # --backend mumps (under mpirun -np K) where MUMPS and MPI were found.
  if(CONEFLOW_HAVE_MUMPS AND name MATCHES "^(backends|step)$")
    target_link_libraries(bench_${name} PRIVATE coneflow_mumps)
  endif()
endforeach()
