# pthead_daemon: the daemon's own code (config, devices, head, sequencer,
# service, server); ptheadd.
add_library(pthead_daemon src/config.cc src/devices.cc src/store.cc src/head.cc src/params.cc
                          src/planner.cc src/sequencer.cc src/sequencer_scene.cc src/service.cc src/service_history.cc src/service_scene.cc
                          src/service_planning.cc src/server.cc src/threads.cc)
add_library(pthead::daemon ALIAS pthead_daemon)
target_include_directories(pthead_daemon PUBLIC include)
target_link_libraries(pthead_daemon PUBLIC pthead::calib pthead::calib_images pthead::sim pthead::drivers spdlog::spdlog
                                            pthead::asio
                                            pthead::protocol
                                     PRIVATE pthead::image pthead::report opencv_imgproc)
pthead_warnings(pthead_daemon)

add_executable(ptheadd src/main.cc)
target_link_libraries(ptheadd PRIVATE pthead::daemon CLI11::CLI11 PkgConfig::SYSTEMD)
pthead_warnings(ptheadd)
install(TARGETS ptheadd RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
