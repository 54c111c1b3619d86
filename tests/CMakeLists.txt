include(GoogleTest)

# pthead_test(<name> SOURCES... LIBS... [PROPERTIES...]) builds one GoogleTest binary and
# registers each of its tests with CTest, with the CTest PROPERTIES given.
function(pthead_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS;PROPERTIES" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main GTest::gmock)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  pthead_warnings(${name})
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  target_compile_definitions(${name} PRIVATE PTHEAD_BIN_DIR="${CMAKE_BINARY_DIR}/bin"
                                             PTHEAD_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
    PROPERTIES LABELS ${name} ${_pthead_test_environment} ${T_PROPERTIES})
endfunction()

# Up to GCC 13 the sanitizer runtime's __tls_get_addr interceptor takes a
# dynamic TLS block at offset 16 of a page for one with glibc 2.19's header
# and reads a bogus range from it; LeakSanitizer's tracer then dies with
# signal 11 at exit, after the test passed, in whichever binary's layout
# happens to put a block there (google/sanitizers#1322; Mudlet fixed the same
# crash the same way). Not intercepting it loses only the leak check of
# memory held solely in other libraries' dynamic TLS.
#
# LSAN_OPTIONS points LeakSanitizer at tests/lsan.supp (fontconfig's
# process-lifetime caches), for the tests and the daemons and tools they
# start alike.
set(_pthead_test_environment)
if(PTHEAD_SANITIZE MATCHES "address")
  set(_pthead_test_environment
      ENVIRONMENT ASAN_OPTIONS=intercept_tls_get_addr=0
      ENVIRONMENT_MODIFICATION LSAN_OPTIONS=set:suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan.supp)
endif()

pthead_test(calib_test
  SOURCES calib/rigid_test.cc calib/camera_model_test.cc calib/closed_form_test.cc
          calib/solver_test.cc calib/quality_test.cc calib/compare_test.cc calib/residuals_test.cc calib/detect_test.cc calib/files_test.cc
          calib/pointing_test.cc calib/exports_test.cc calib/verify_test.cc
          calib/planning_test.cc calib/features_test.cc calib/scene_solver_test.cc
          calib/scene_test.cc calib/scene_check_test.cc
  LIBS pthead::calib pthead::calib_images pthead::sim Ceres::ceres yaml-cpp opencv_imgcodecs opencv_imgproc
       opencv_calib3d)
target_include_directories(calib_test PRIVATE ${CMAKE_SOURCE_DIR}/calib/src)

pthead_test(base_test SOURCES base/files_test.cc base/json_io_test.cc base/json_text_test.cc
  LIBS pthead::base nlohmann_json::nlohmann_json)
pthead_test(docs_test SOURCES docs/links_test.cc LIBS)
pthead_test(image_test SOURCES image/codec_test.cc image/file_test.cc
  LIBS pthead::image opencv_imgcodecs)
pthead_test(report_test SOURCES report/report_test.cc LIBS pthead::report pthead::sim opencv_imgcodecs)
pthead_test(protocol_test SOURCES protocol/jsonrpc_test.cc LIBS pthead::protocol)
pthead_test(drivers_test SOURCES drivers/units_test.cc drivers/serial_ptu_test.cc
  drivers/fake_v4l2.cc drivers/v4l2_camera_test.cc drivers/ptu_reply_test.cc
  LIBS pthead::drivers pthead::sim opencv_imgcodecs)
pthead_test(daemon_test SOURCES daemon/config_test.cc daemon/devices_test.cc daemon/head_test.cc
  daemon/sequencer_test.cc daemon/server_test.cc daemon/service_test.cc daemon/store_test.cc
  drivers/fake_v4l2.cc LIBS pthead::daemon pthead::harness opencv_imgcodecs)
pthead_test(tools_test SOURCES tools/cli_test.cc LIBS pthead::harness)
target_compile_definitions(tools_test PRIVATE
  PTHEAD_IMAGES_MODULE="${PTHEAD_IMAGES_MODULE_DIR}/pthead-calibrate-images.so")
add_dependencies(tools_test ptheadd ptheadctl pthead-calibrate pthead-synth pthead-sim-ptu)
pthead_test(sim_test SOURCES sim/scene_test.cc sim/unit_and_camera_test.cc sim/ptu_firmware_test.cc
                            sim/surroundings_test.cc
  LIBS pthead::sim pthead::calib_images opencv_features2d)
# Aravis's fake GigE Vision camera on 127.0.0.1: one at a time holds the
# GVCP port, so these tests never run in parallel with each other.
pthead_test(aravis_test SOURCES drivers/aravis_camera_test.cc
  LIBS pthead::drivers pthead::calib_images pthead::daemon PkgConfig::ARAVIS opencv_imgproc
  PROPERTIES RESOURCE_LOCK gvcp_port)
# ptheadd end to end, on the simulated head.
pthead_test(daemon_it_test SOURCES daemon/daemon_it_test.cc
  LIBS pthead::harness pthead::calib_images)
add_dependencies(daemon_it_test ptheadd pthead-calibrate)
# The systemd units, checked with systemd-analyze.
pthead_test(systemd_test SOURCES systemd/units_test.cc LIBS)
target_compile_definitions(systemd_test PRIVATE PTHEAD_UNIT_DIR="${CMAKE_BINARY_DIR}/systemd/test"
                                                 PTHEAD_BUILD_DIR="${CMAKE_BINARY_DIR}"
                                                 PTHEAD_PREFIX="${CMAKE_INSTALL_PREFIX}")
add_dependencies(systemd_test ptheadd)
