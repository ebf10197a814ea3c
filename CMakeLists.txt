# Paintbrush: interactive semantic 3D mapping (server, wearable clients, tools).
cmake_minimum_required(VERSION 3.25)

# ccache before project() so that it is picked up as the compiler launcher. With debug info (the
# sanitizer presets' -g1) ccache would key each object on the build folder's absolute path, so
# a fresh clone elsewhere (CI's) would miss every object an earlier build left; CCACHE_NOHASHDIR
# shares them (CCACHE_BASEDIR, set by the scripts and presets, makes the paths relative).
find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_C_COMPILER_LAUNCHER env CCACHE_NOHASHDIR=1 "${CCACHE_PROGRAM}")
  set(CMAKE_CXX_COMPILER_LAUNCHER env CCACHE_NOHASHDIR=1 "${CCACHE_PROGRAM}")
endif()

# C is needed because idlc emits C for the DDS envelope.
project(Paintbrush VERSION 0.1.0 LANGUAGES C CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

option(PAINTBRUSH_BUILD_TESTS "Build unit, integration and scenario tests" ON)
option(PAINTBRUSH_NATIVE "Tune for this machine's CPU (-march=native): the binaries may not run \
on another machine" OFF)
option(PAINTBRUSH_WERROR "Treat warnings in our own code as errors (CI)" OFF)
option(PAINTBRUSH_BUILD_BENCH "Build paintbrush-bench, paintbrush-eval and their helper programs"
  ON)
set(PAINTBRUSH_SANITIZE "" CACHE STRING
  "Sanitizers for every target: empty, \"address,undefined\" or \"thread\"")
set_property(CACHE PAINTBRUSH_SANITIZE PROPERTY STRINGS "" "address,undefined" "thread")

# Warnings are applied per target (private, through paintbrush_warnings), so only our own code
# is checked; third-party and generated headers are included as system headers (below).
add_library(paintbrush_warnings INTERFACE)
target_compile_options(paintbrush_warnings INTERFACE
  -Wall -Wextra -Wshadow -Wduplicated-cond -Wlogical-op
  # GCC 12 reports overlapping memcpy inside libstdc++'s inlined std::string operator+ at -O3
  # (GCC bugs 105329, 105651): a false positive in the library's code, not ours.
  -Wno-restrict
  "$<$<COMPILE_LANGUAGE:CXX>:-Wnon-virtual-dtor;-Woverloaded-virtual;-Wold-style-cast>"
  $<$<BOOL:${PAINTBRUSH_WERROR}>:-Werror>)

# Applied to every target alike: Eigen's alignment (and so the layout of structs holding Eigen
# types) depends on the ISA, so mixing flags across translation units breaks the ABI.
if(PAINTBRUSH_NATIVE)
  add_compile_options(-march=native)
  # With AVX-512, GCC 12 reports an uninitialised `__Y` inside its own avx512fintrin.h wherever
  # Eigen's kernels inline _mm512_extractf64x4_pd (GCC bug 105593): kept a warning, not an error.
  target_compile_options(paintbrush_warnings INTERFACE -Wno-error=maybe-uninitialized)
endif()
add_compile_options($<$<CONFIG:Release>:-O3>)
add_library(paintbrush_optimise INTERFACE)  # kept as a seam for per-target tuning

# Sanitizers instrument every target (ours and the tests) and link their runtimes; third-party
# libraries stay uninstrumented (but for libtbb under TSan, below), so TSan needs tests/tsan.supp
# for their internals.
if(PAINTBRUSH_SANITIZE)
  if(NOT PAINTBRUSH_SANITIZE MATCHES "^(address,undefined|thread)$")
    message(FATAL_ERROR "PAINTBRUSH_SANITIZE must be empty, \"address,undefined\" or \"thread\", "
      "not \"${PAINTBRUSH_SANITIZE}\"")
  endif()
  add_compile_options(-fsanitize=${PAINTBRUSH_SANITIZE} -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${PAINTBRUSH_SANITIZE})
  if(PAINTBRUSH_SANITIZE STREQUAL "address,undefined")
    # Undefined behaviour aborts instead of printing and going on, so the test fails on it.
    add_compile_options(-fno-sanitize-recover=undefined)
  endif()
endif()
# How many times slower than a plain build a sanitized one runs. Liveliness leases stretch by it
# (common/transport/streams.h), so that a process the sanitizer slows is not taken for vanished;
# so do the tests' waits and ctest's timeout (tests/CMakeLists.txt).
set(PAINTBRUSH_TIME_SCALE 1)
if(PAINTBRUSH_SANITIZE STREQUAL "address,undefined")
  set(PAINTBRUSH_TIME_SCALE 2)
elseif(PAINTBRUSH_SANITIZE STREQUAL "thread")
  set(PAINTBRUSH_TIME_SCALE 4)
endif()
if(NOT PAINTBRUSH_TIME_SCALE EQUAL 1)
  add_compile_definitions(PAINTBRUSH_TIME_SCALE=${PAINTBRUSH_TIME_SCALE})
endif()
# TSan sees only the synchronisation of instrumented code, and TBB (ours, OpenCV's and OpenVDB's
# thread pool) hands tasks between threads inside libtbb. scripts/tsan_tbb.sh builds libtbb with
# TSan; an RPATH (not RUNPATH: it also applies to the libraries' own dependencies) makes every
# binary, and OpenCV and OpenVDB inside it, load that copy.
set(PAINTBRUSH_TSAN_TBB_DIR "" CACHE PATH
  "With PAINTBRUSH_SANITIZE=thread: the prefix of a TSan-built libtbb (scripts/tsan_tbb.sh)")
if(PAINTBRUSH_TSAN_TBB_DIR)
  if(NOT PAINTBRUSH_SANITIZE STREQUAL "thread")
    message(FATAL_ERROR "PAINTBRUSH_TSAN_TBB_DIR is only for PAINTBRUSH_SANITIZE=thread")
  endif()
  if(NOT EXISTS "${PAINTBRUSH_TSAN_TBB_DIR}/lib/libtbb.so.12")
    message(FATAL_ERROR "${PAINTBRUSH_TSAN_TBB_DIR}/lib/libtbb.so.12 is missing: run "
      "scripts/tsan_tbb.sh ${PAINTBRUSH_TSAN_TBB_DIR}")
  endif()
  add_link_options(-Wl,--disable-new-dtags "-Wl,-rpath,${PAINTBRUSH_TSAN_TBB_DIR}/lib")
endif()
# libFuzzer targets (tests/fuzz/): clang only, in a build directory of their own, with
# PAINTBRUSH_SANITIZE=address,undefined (scripts/fuzz.sh). Our libraries get coverage counters.
option(PAINTBRUSH_FUZZ "Build the libFuzzer targets of tests/fuzz (clang)" OFF)
if(PAINTBRUSH_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "PAINTBRUSH_FUZZ needs clang (CXX=clang++), not ${CMAKE_CXX_COMPILER_ID}")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs calib3d features2d)
find_package(Protobuf REQUIRED)
find_package(CycloneDDS REQUIRED)
find_package(TBB REQUIRED)
# OpenVDB ships only a find module; it must come after TBB.
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
find_package(OpenVDB REQUIRED)

include_directories(${CMAKE_SOURCE_DIR})
# OpenCV's headers come in through a plain include path, and protoc's and idlc's generated headers
# live in the build tree: as system headers their warnings are not ours.
include_directories(SYSTEM ${OpenCV_INCLUDE_DIRS} ${CMAKE_BINARY_DIR})
if(PAINTBRUSH_BUILD_TESTS)
  enable_testing()
endif()

include(proto/protos.cmake)
add_subdirectory(common)
add_subdirectory(client)
add_subdirectory(server)
add_subdirectory(tests)
if(PAINTBRUSH_FUZZ)
  add_subdirectory(tests/fuzz)
endif()

# `cmake --install build --prefix P`: the programs in P/bin and deploy/ in P/share/paintbrush/deploy,
# where they look for it relative to themselves (common/options.h, ProjectRoot()).
set(paintbrush_programs paintbrush-server paintbrush-client paintbrush-sim)
if(PAINTBRUSH_BUILD_BENCH)
  list(APPEND paintbrush_programs paintbrush-bench paintbrush-eval)
endif()
install(TARGETS ${paintbrush_programs} RUNTIME DESTINATION bin)
install(DIRECTORY deploy/ DESTINATION share/paintbrush/deploy)
