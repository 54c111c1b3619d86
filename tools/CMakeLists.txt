# The command-line tools. Each links only the modules it needs.
add_executable(pthead-calibrate pthead_calibrate.cc)
target_link_libraries(pthead-calibrate PRIVATE pthead::calib pthead::calib_images pthead::report CLI11::CLI11)
pthead_warnings(pthead-calibrate)

add_executable(ptheadctl ptheadctl.cc)
target_link_libraries(ptheadctl PRIVATE pthead::protocol CLI11::CLI11)
pthead_warnings(ptheadctl)

add_executable(pthead-synth pthead_synth.cc)
target_link_libraries(pthead-synth PRIVATE pthead::sim pthead::calib pthead::image CLI11::CLI11)
pthead_warnings(pthead-synth)

install(TARGETS pthead-calibrate ptheadctl pthead-synth RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

add_executable(pthead-sim-ptu pthead_sim_ptu.cc)
target_link_libraries(pthead-sim-ptu PRIVATE pthead::sim CLI11::CLI11)
pthead_warnings(pthead-sim-ptu)
install(TARGETS pthead-sim-ptu RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
