# Every third-party dependency, found with find_package or pkg-config. A
# missing one stops configuration naming the Debian package that provides it
# (scripts/bootstrap installs them all).

function(pthead_missing what debian_package)
  message(FATAL_ERROR
    "${what} was not found. Install the Debian package '${debian_package}' "
    "(sudo apt-get install ${debian_package}), or run scripts/bootstrap, "
    "which installs everything pthead needs.")
endfunction()

macro(pthead_find_package name debian_package)
  find_package(${name} ${ARGN} QUIET)
  if(NOT ${name}_FOUND)
    pthead_missing(${name} ${debian_package})
  endif()
endmacro()

find_package(PkgConfig QUIET)
if(NOT PKG_CONFIG_FOUND)
  pthead_missing(pkg-config pkg-config)
endif()

macro(pthead_find_pkgconfig target module debian_package)
  pkg_check_modules(${target} QUIET IMPORTED_TARGET ${module})
  if(NOT ${target}_FOUND)
    pthead_missing("${module} (pkg-config)" ${debian_package})
  endif()
endmacro()

pthead_find_package(Threads build-essential)
pthead_find_package(Eigen3 libeigen3-dev 3.4 NO_MODULE)
pthead_find_package(Ceres libceres-dev)
pthead_find_package(OpenCV libopencv-dev COMPONENTS core imgproc imgcodecs calib3d)
pthead_find_package(nlohmann_json nlohmann-json3-dev 3.10)
pthead_find_package(spdlog libspdlog-dev)
pthead_find_package(CLI11 libcli11-dev)
pthead_find_package(yaml-cpp libyaml-cpp-dev)
pthead_find_package(PNG libpng-dev)
pthead_find_package(JPEG libjpeg62-turbo-dev)
pthead_find_pkgconfig(LIBSERIAL libserial libserial-dev)
pthead_find_pkgconfig(SYSTEMD libsystemd libsystemd-dev)
pthead_find_pkgconfig(ARAVIS aravis-0.8 "libaravis-dev libusb-1.0-0-dev")
pthead_find_pkgconfig(CAIRO cairo libcairo2-dev)

if(PTHEAD_BUILD_TESTS)
  pthead_find_package(GTest libgtest-dev)
endif()
if(PTHEAD_BUILD_BENCH)
  pthead_find_package(benchmark libbenchmark-dev)
endif()

# Standalone asio is header-only, without a CMake package of its own.
find_path(ASIO_INCLUDE_DIR asio.hpp)
if(NOT ASIO_INCLUDE_DIR)
  pthead_missing(asio libasio-dev)
endif()
add_library(pthead_asio INTERFACE)
add_library(pthead::asio ALIAS pthead_asio)
target_include_directories(pthead_asio SYSTEM INTERFACE ${ASIO_INCLUDE_DIR})
# Under AddressSanitizer asio 1.22 frees some handler memory it took with
# aligned_alloc through operator delete (alloc-dealloc-mismatch): have it use
# operator new and delete throughout.
target_compile_definitions(pthead_asio INTERFACE ASIO_STANDALONE ASIO_NO_DEPRECATED
                                                 ASIO_DISABLE_STD_ALIGNED_ALLOC)
target_link_libraries(pthead_asio INTERFACE Threads::Threads)
