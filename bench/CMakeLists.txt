# Benchmarks: programs that print figures (accuracy, speed); never pass/fail.
add_executable(calib_bench calib_bench.cc)
target_link_libraries(calib_bench PRIVATE pthead::calib pthead::sim opencv_calib3d opencv_imgproc
                                          opencv_imgcodecs)
pthead_warnings(calib_bench)
set_target_properties(calib_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)

add_executable(render_bench render_bench.cc)
target_link_libraries(render_bench PRIVATE pthead::sim benchmark::benchmark)
pthead_warnings(render_bench)
set_target_properties(render_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
