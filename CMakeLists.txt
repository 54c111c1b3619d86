cmake_minimum_required(VERSION 3.25)
# RelWithDebInfo keeps line tables only (-g1): backtraces and the
# sanitizers' reports still name files and lines, and a build takes a third
# less time than with full debug information (-g).
set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O2 -g1 -DNDEBUG" CACHE STRING "C++ flags of RelWithDebInfo builds")
project(pthead VERSION 0.1.0 DESCRIPTION "Pan-tilt camera head daemon and calibrator" LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(PTHEAD_WERROR "Treat warnings as errors in pthead's own code (scripts/test and CI turn it on)" OFF)
set(PTHEAD_SANITIZE "" CACHE STRING
    "Comma-separated sanitizers for the whole build, e.g. address,undefined or thread")
option(PTHEAD_BUILD_TESTS "Build the GoogleTest suite" ON)
option(PTHEAD_BUILD_BENCH "Build the benchmarks under bench/" ON)
option(PTHEAD_FUZZ "Build the libFuzzer targets under fuzz/ (clang only)" OFF)

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
# pthead-calibrate's images module (tools/) is a shared object made of the
# static module libraries: they are compiled position-independent.
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_SOURCE_DIR}/cmake)
include(PtheadOptions)
include(PtheadDependencies)
include(GNUInstallDirs)
# Where pthead-calibrate finds its images module, from its own folder.
file(RELATIVE_PATH PTHEAD_IMAGES_MODULE_DIR ${CMAKE_INSTALL_FULL_BINDIR}
     ${CMAKE_INSTALL_FULL_LIBDIR}/pthead)

# Modules, in dependency order: each depends only on those above it.
add_subdirectory(base)      # Result/Error vocabulary, version
add_subdirectory(image)     # PNG, JPEG and PNM files to and from cv::Mat
add_subdirectory(calib)     # the calibration math, detection, file formats
add_subdirectory(report)    # the HTML report of a calibration or a verification
add_subdirectory(protocol)  # JSON-RPC 2.0 messages
add_subdirectory(drivers)   # hardware interfaces and real drivers
add_subdirectory(sim)       # simulated head implementing the driver interfaces
add_subdirectory(daemon)    # ptheadd
add_subdirectory(tools)     # ptheadctl, pthead-calibrate, pthead-synth
add_subdirectory(systemd)   # units, sysusers, installed config
include(PtheadPackage)      # the .deb (scripts/package)

if(PTHEAD_BUILD_TESTS OR PTHEAD_BUILD_BENCH)
  add_subdirectory(harness)  # ptheadd on the simulated head, for tests and benchmarks
endif()
if(PTHEAD_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(PTHEAD_FUZZ)
  add_subdirectory(fuzz)
endif()
if(PTHEAD_BUILD_BENCH)
  add_subdirectory(bench)
endif()
