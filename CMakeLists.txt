cmake_minimum_required(VERSION 3.20)
project(ptsil VERSION 0.1.0 LANGUAGES CXX)

# ptsil: silhouettes of point clouds via local umbrella reconstruction.
# Targets: ptsil::core (geometry, Eigen public, nanoflann private), ptsil::proto (the wire),
# ptsil-server, ptsil-client, tests and benchmarks.

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(PTSIL_BUILD_TESTS "Build the test suite" ON)
option(PTSIL_BUILD_BENCH "Build the benchmarks" ON)
option(PTSIL_BUILD_SERVICE "Build proto, server and client (needs gRPC)" ON)
option(PTSIL_SANITIZE "Build with AddressSanitizer and UBSan" OFF)
option(PTSIL_FUZZ "Build the libFuzzer targets in fuzz/ (clang; implies PTSIL_SANITIZE)" OFF)
option(PTSIL_BUILD_WEB "Build the browser viewer (client/web, needs Node.js and npm) into the server" ON)
option(PTSIL_MESH_TESTS "Register the real-mesh threshold tests (label meshes; meshes from deploy/fetch-meshes.sh)" OFF)
option(PTSIL_TARGET_TESTS "Register the synthetic quality thresholds not met yet (label targets)" OFF)

find_package(Threads REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nanoflann REQUIRED)

# Project-wide warning and sanitizer settings live on one interface target, not global flags.
add_library(ptsil_build_flags INTERFACE)
target_compile_features(ptsil_build_flags INTERFACE cxx_std_17)
target_compile_options(ptsil_build_flags INTERFACE -Wall -Wextra)
if(PTSIL_SANITIZE OR PTSIL_FUZZ)
  # Any report fails: UBSan aborts like ASan instead of printing and going on.
  target_compile_options(ptsil_build_flags INTERFACE -fsanitize=address,undefined
    -fno-sanitize-recover=all -fno-omit-frame-pointer)
  target_link_options(ptsil_build_flags INTERFACE -fsanitize=address,undefined)
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    # GCC 12's sanitizer instrumentation makes libstdc++'s own std::regex warn
    # (-Wmaybe-uninitialized in std::function's move inside _State, GCC bug 105616; a bare
    # `std::regex re(s);` does it, and valgrind finds no uninitialised read there). Builds
    # without sanitizers keep the warning.
    target_compile_options(ptsil_build_flags INTERFACE -Wno-maybe-uninitialized)
  endif()
endif()
if(PTSIL_FUZZ)
  target_compile_options(ptsil_build_flags INTERFACE -fsanitize=fuzzer-no-link)
endif()

add_subdirectory(core)

if(PTSIL_BUILD_SERVICE)
  find_package(Protobuf REQUIRED)
  find_package(gRPC CONFIG REQUIRED)
  find_package(spdlog REQUIRED)
  find_package(prometheus-cpp CONFIG REQUIRED)
  if(PTSIL_BUILD_WEB)
    include(cmake/web_viewer.cmake)
  endif()
  foreach(dir proto server client)
    if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
      add_subdirectory(${dir})
    endif()
  endforeach()
endif()

if(PTSIL_FUZZ)
  add_subdirectory(fuzz)
endif()

if(PTSIL_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  add_subdirectory(tests)
endif()

if(PTSIL_BUILD_BENCH AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench/CMakeLists.txt)
  find_package(benchmark QUIET)
  add_subdirectory(bench)
endif()
