# pthead_drivers: the hardware interfaces (PanTiltUnit, Camera) and the real
# drivers behind them. Depends on base, and on image (privately: a camera's
# MJPEG frames are decoded with it).
add_library(pthead_drivers src/serial_ptu.cc src/ptu_line.cc src/ptu_reply.cc src/pan_tilt_unit.cc src/v4l2_camera.cc
                           src/aravis_camera.cc)
add_library(pthead::drivers ALIAS pthead_drivers)
target_include_directories(pthead_drivers PUBLIC include)
target_link_libraries(pthead_drivers PUBLIC pthead::base opencv_core
                                     PRIVATE PkgConfig::LIBSERIAL PkgConfig::ARAVIS Threads::Threads util
                                             pthead::image)
pthead_warnings(pthead_drivers)
