# pthead_sim: the simulated head. Ground truth, projection and rendering of
# the chart; it stands in for the hardware drivers.
add_library(pthead_sim
  src/camera.cc
  src/config.cc
  src/motion.cc
  src/pan_tilt.cc
  src/ptu_firmware.cc
  src/scenarios.cc
  src/scene.cc
  src/surroundings.cc)
add_library(pthead::sim ALIAS pthead_sim)
target_include_directories(pthead_sim PUBLIC include)
target_link_libraries(pthead_sim PUBLIC pthead::calib pthead::drivers opencv_core Threads::Threads
                                 PRIVATE opencv_imgproc util)
pthead_warnings(pthead_sim)
