include(GoogleTest)

# pthead_test(<name> SOURCES... LIBS...) builds one GoogleTest binary and
# registers each of its tests with CTest.
function(pthead_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main GTest::gmock)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  pthead_warnings(${name})
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
    PROPERTIES ENVIRONMENT "PTHEAD_BIN_DIR=${CMAKE_BINARY_DIR}/bin;PTHEAD_SOURCE_DIR=${CMAKE_SOURCE_DIR}")
endfunction()

pthead_test(calib_test
  SOURCES calib/rigid_test.cc calib/camera_model_test.cc calib/closed_form_test.cc
          calib/solver_test.cc calib/residuals_test.cc calib/detect_test.cc calib/files_test.cc
  LIBS pthead::calib pthead::sim Ceres::ceres opencv_imgcodecs opencv_imgproc opencv_calib3d)
target_include_directories(calib_test PRIVATE ${CMAKE_SOURCE_DIR}/calib/src)
