# Benchmarks: programs that print figures (accuracy, speed); never pass/fail.
add_executable(calib_bench calib_bench.cc)
target_link_libraries(calib_bench PRIVATE pthead::calib pthead::calib_images pthead::sim opencv_calib3d opencv_imgproc
                                          opencv_imgcodecs)
pthead_warnings(calib_bench)
set_target_properties(calib_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)

add_executable(render_bench render_bench.cc)
target_link_libraries(render_bench PRIVATE pthead::sim benchmark::benchmark)
pthead_warnings(render_bench)
set_target_properties(render_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)

add_executable(daemon_bench daemon_bench.cc)
target_link_libraries(daemon_bench PRIVATE pthead::daemon pthead::harness Threads::Threads)
target_compile_definitions(daemon_bench PRIVATE PTHEAD_BIN_DIR="${CMAKE_BINARY_DIR}/bin"
                                                PTHEAD_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
add_dependencies(daemon_bench ptheadd)
pthead_warnings(daemon_bench)
set_target_properties(daemon_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)

add_executable(axes_bench axes_bench.cc)
target_link_libraries(axes_bench PRIVATE pthead::calib_images pthead::sim)
pthead_warnings(axes_bench)
set_target_properties(axes_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)

# Whole processes, start to exit: pthead-calibrate against OpenCV alone.
# opencv_points_reference: the same without imgcodecs (measured points only),
# as an OpenCV-only tool of a user's would solve them: 26 libraries, not 144.
add_executable(opencv_reference opencv_reference.cc)
target_link_libraries(opencv_reference PRIVATE Eigen3::Eigen nlohmann_json::nlohmann_json
                                               opencv_calib3d opencv_imgproc opencv_imgcodecs)
target_compile_definitions(opencv_reference PRIVATE PTHEAD_REFERENCE_READS_IMAGES)
add_executable(opencv_points_reference opencv_reference.cc)
target_link_libraries(opencv_points_reference PRIVATE Eigen3::Eigen nlohmann_json::nlohmann_json
                                                      opencv_calib3d opencv_imgproc)
foreach(reference opencv_reference opencv_points_reference)
  pthead_warnings(${reference})
  set_target_properties(${reference} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
endforeach()

add_executable(startup_bench startup_bench.cc)
target_link_libraries(startup_bench PRIVATE nlohmann_json::nlohmann_json)
target_compile_definitions(startup_bench PRIVATE PTHEAD_BIN_DIR="${CMAKE_BINARY_DIR}/bin"
                                                 PTHEAD_BENCH_DIR="${CMAKE_BINARY_DIR}/bench"
                                                 PTHEAD_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
add_dependencies(startup_bench pthead-calibrate pthead-synth ptheadd ptheadctl opencv_reference
                 opencv_points_reference)
pthead_warnings(startup_bench)
set_target_properties(startup_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)

add_executable(plan_bench plan_bench.cc)
target_link_libraries(plan_bench PRIVATE pthead::calib pthead::daemon pthead::sim)
pthead_warnings(plan_bench)
set_target_properties(plan_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)

add_executable(planned_bench planned_bench.cc)
target_link_libraries(planned_bench PRIVATE pthead::harness Threads::Threads)
target_compile_definitions(planned_bench PRIVATE PTHEAD_BIN_DIR="${CMAKE_BINARY_DIR}/bin"
                                                 PTHEAD_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
add_dependencies(planned_bench ptheadd)
pthead_warnings(planned_bench)
set_target_properties(planned_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)

add_executable(quality_bench quality_bench.cc)
target_link_libraries(quality_bench PRIVATE pthead::harness Threads::Threads)
target_compile_definitions(quality_bench PRIVATE PTHEAD_BIN_DIR="${CMAKE_BINARY_DIR}/bin"
                                                 PTHEAD_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
add_dependencies(quality_bench ptheadd)
pthead_warnings(quality_bench)
set_target_properties(quality_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)

add_executable(compare_bench compare_bench.cc)
target_link_libraries(compare_bench PRIVATE pthead::calib pthead::sim pthead::harness
                                            Threads::Threads)
target_compile_definitions(compare_bench PRIVATE PTHEAD_BIN_DIR="${CMAKE_BINARY_DIR}/bin"
                                                 PTHEAD_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
add_dependencies(compare_bench ptheadd)
pthead_warnings(compare_bench)
set_target_properties(compare_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)

add_executable(scene_bench scene_bench.cc)
target_link_libraries(scene_bench PRIVATE pthead::calib pthead::calib_images pthead::sim
                                          opencv_features2d opencv_stitching)
pthead_warnings(scene_bench)
set_target_properties(scene_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)

add_executable(scene_check_bench scene_check_bench.cc)
target_link_libraries(scene_check_bench PRIVATE pthead::calib pthead::calib_images pthead::sim)
pthead_warnings(scene_check_bench)
set_target_properties(scene_check_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
