# A downstream project, used by the consumer_package and consumer_subdirectory CTests
# (tests/consumer/run_consumer.cmake). It is what a user writes:
#
#   find_package(coneflow REQUIRED)            # installed: CMAKE_PREFIX_PATH=<prefix>
#   target_link_libraries(app PRIVATE coneflow::coneflow)
#
# or, with CONSUMER_MODE=subdirectory, add_subdirectory(<coneflow source>) and the same target.
cmake_minimum_required(VERSION 3.16)
project(coneflow_consumer LANGUAGES CXX)

set(CONSUMER_MODE "package" CACHE STRING "package (find_package) or subdirectory")
option(CONSUMER_WITH_CHOLMOD "Also link coneflow::cholmod and call CHOLMOD" OFF)

if(CONSUMER_MODE STREQUAL "package")
  if(CONSUMER_WITH_CHOLMOD)
    find_package(coneflow 0.1 REQUIRED COMPONENTS cholmod)
  else()
    find_package(coneflow 0.1 REQUIRED)
  endif()
  # The headers must come from the install prefix, not from a source tree.
  get_target_property(dirs coneflow::coneflow INTERFACE_INCLUDE_DIRECTORIES)
  message(STATUS "coneflow::coneflow include directories: ${dirs}")
  if(CONSUMER_EXPECT_PREFIX AND NOT dirs MATCHES "^${CONSUMER_EXPECT_PREFIX}")
    message(FATAL_ERROR "coneflow found outside ${CONSUMER_EXPECT_PREFIX}: ${dirs}")
  endif()
  # Installed with CGAL and CGAL is here: the package config must have linked it.
  get_target_property(links coneflow::coneflow INTERFACE_LINK_LIBRARIES)
  message(STATUS "coneflow::coneflow links: ${links}")
  if(coneflow_BUILT_WITH_CGAL AND CGAL_FOUND AND NOT "CGAL::CGAL" IN_LIST links)
    message(FATAL_ERROR "coneflow::coneflow does not link CGAL::CGAL although CGAL was found")
  endif()
  if(NOT "Eigen3::Eigen" IN_LIST links)
    message(FATAL_ERROR "coneflow::coneflow does not link Eigen3::Eigen")
  endif()
elseif(CONSUMER_MODE STREQUAL "subdirectory")
  if(NOT CONEFLOW_SOURCE_DIR)
    message(FATAL_ERROR "CONSUMER_MODE=subdirectory needs -DCONEFLOW_SOURCE_DIR=<coneflow>")
  endif()
  add_subdirectory(${CONEFLOW_SOURCE_DIR} coneflow)
  if(CONSUMER_WITH_CHOLMOD AND NOT TARGET coneflow::cholmod)
    message(FATAL_ERROR "coneflow::cholmod missing after add_subdirectory")
  endif()
else()
  message(FATAL_ERROR "CONSUMER_MODE = ${CONSUMER_MODE}: allowed are package, subdirectory")
endif()

# One program per entry header: solver.hpp (main.cpp), fem.hpp, and (CONSUMER_UMBRELLA, set by
# the installed-package test) the full umbrella, which needs CGAL: the package config links
# CGAL::CGAL when it finds it. The umbrella's parse is the slow part, so the subdirectory test
# leaves it out.
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE coneflow::coneflow)
add_executable(consumer_fem fem_main.cpp)
target_link_libraries(consumer_fem PRIVATE coneflow::coneflow)
option(CONSUMER_UMBRELLA "Also build consumer_umbrella (the full umbrella; needs CGAL)" OFF)
if(CONSUMER_UMBRELLA)
  find_package(CGAL REQUIRED)
  add_executable(consumer_umbrella umbrella_main.cpp)
  target_link_libraries(consumer_umbrella PRIVATE coneflow::coneflow)
endif()
if(CONSUMER_WITH_CHOLMOD)
  target_link_libraries(consumer PRIVATE coneflow::cholmod)
  target_compile_definitions(consumer PRIVATE CONSUMER_WITH_CHOLMOD=1)
endif()
