cmake_minimum_required(VERSION 3.20)
project(granflow VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(GRANFLOW_OPENMP "Thread the force loop with OpenMP" ON)
option(GRANFLOW_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(GRANFLOW_BENCHMARKS "Build the Google Benchmark programs" ON)
option(GRANFLOW_TESTS "Build the GoogleTest suite" ON)
option(GRANFLOW_FUZZ "Build the libFuzzer targets of tests/fuzz (clang only; ASan + UBSan)" OFF)

# No FMA contraction anywhere (GCC contracts a*b+c by default where the target has FMA): every
# build rounds as the scalar engine does, the pair kernel's lane builds and target_clones included,
# whatever -march is given; applied to every target, since the engine's inline functions are
# compiled into the tests and benchmarks too.
add_compile_options(-ffp-contract=off)

# Our own code is warning-free; third-party headers come in as SYSTEM includes.
set(GRANFLOW_WARNINGS -Wall -Wextra -Werror)
if(GRANFLOW_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(GRANFLOW_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang" OR NOT CMAKE_C_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "GRANFLOW_FUZZ needs clang (libFuzzer): configure with -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++")
  endif()
  # Everything is instrumented for coverage and checked by ASan + UBSan; only the fuzz targets
  # link libFuzzer's main (tests/fuzz/CMakeLists.txt). clang's warnings differ from g++'s, on
  # which the -Werror policy is kept.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
  set(GRANFLOW_WARNINGS -Wall -Wextra)
endif()

find_package(PkgConfig REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(Boost REQUIRED COMPONENTS program_options)
find_package(fmt REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(Threads REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
if(GRANFLOW_OPENMP)
  find_package(OpenMP REQUIRED)
else()
  # The programs then run every loop on one thread: an OpenMP pragma is meant to be ignored.
  # The tests and benchmarks set thread counts and need OpenMP.
  list(APPEND GRANFLOW_WARNINGS -Wno-unknown-pragmas)
  if(GRANFLOW_TESTS OR GRANFLOW_BENCHMARKS)
    message(FATAL_ERROR "GRANFLOW_OPENMP=OFF builds sim and analyze only: configure with -DGRANFLOW_TESTS=OFF -DGRANFLOW_BENCHMARKS=OFF")
  endif()
endif()

# Code version and git commit, recorded in every run directory (refreshed at every build).
set(GRANFLOW_VERSION_HEADER ${CMAKE_BINARY_DIR}/generated/granflow/version.hpp)
add_custom_target(granflow_version
  COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_SOURCE_DIR} -DOUT=${GRANFLOW_VERSION_HEADER}
          -DPROJECT_VERSION=${PROJECT_VERSION} -P ${CMAKE_SOURCE_DIR}/cmake/version.cmake
  BYPRODUCTS ${GRANFLOW_VERSION_HEADER}
  COMMENT "Recording the git commit")

add_subdirectory(common)
add_subdirectory(sim)
add_subdirectory(analyze)
if(GRANFLOW_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
# The fuzz targets' replay programs run every seed and regression input as ordinary tests.
if(GRANFLOW_TESTS OR GRANFLOW_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
if(GRANFLOW_BENCHMARKS)
  add_subdirectory(bench)
endif()
