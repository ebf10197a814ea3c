# Paintbrush: interactive semantic 3D mapping (server, wearable clients, tools).
cmake_minimum_required(VERSION 3.25)

# ccache before project() so that it is picked up as the compiler launcher.
find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_C_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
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

# Warnings are applied per target (private), so third-party headers are not affected.
add_library(paintbrush_warnings INTERFACE)
target_compile_options(paintbrush_warnings INTERFACE -Wall -Wextra)
# The machine the service runs on is the machine it is built on (backpack, CI): use its ISA.
# Applied to every target alike: Eigen's alignment (and so the layout of structs holding Eigen
# types) depends on the ISA, so mixing flags across translation units breaks the ABI.
add_compile_options($<$<CONFIG:Release>:-O3> $<$<CONFIG:Release>:-march=native>)
add_library(paintbrush_optimise INTERFACE)  # kept as a seam for per-target tuning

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
if(PAINTBRUSH_BUILD_TESTS)
  enable_testing()
endif()

include(proto/protos.cmake)
add_subdirectory(common)
add_subdirectory(client)
add_subdirectory(server)
add_subdirectory(tests)
