# libFuzzer targets for coneflow's readers, a project of its own (clang only):
#   cmake -S tests/fuzz -B build-fuzz -DCMAKE_CXX_COMPILER=clang++ && cmake --build build-fuzz
#   ./build-fuzz/fuzz_cbf -max_total_time=60 <scratch corpus dir> tests/fuzz/cbf
# Each target is built with ASan and UBSan (any report aborts, so it counts as a crash), and
# treats coneflow::Error as the expected outcome of a bad input: anything else (a crash, a leak,
# another exception, a hang) is a bug. .ci/run runs each target for a bounded time.
cmake_minimum_required(VERSION 3.16)
project(coneflow_fuzz CXX)

if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "the fuzz targets need clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
find_package(Eigen3 3.4 REQUIRED NO_MODULE)

set(fuzz_flags -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all
               -fno-omit-frame-pointer)
foreach(target cbf gmsh checkpoint surface)
  add_executable(fuzz_${target} fuzz_${target}.cpp)
  target_include_directories(fuzz_${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../../include)
  target_link_libraries(fuzz_${target} PRIVATE Eigen3::Eigen)
  target_compile_options(fuzz_${target} PRIVATE ${fuzz_flags})
  target_link_options(fuzz_${target} PRIVATE ${fuzz_flags})
endforeach()
