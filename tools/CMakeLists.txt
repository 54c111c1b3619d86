# The command-line tools. Each links only the modules it needs.
# pthead-calibrate links no OpenCV and no Cairo: what it does with images is
# in pthead-calibrate-images.so (images_module.h), loaded when needed from
# the same place relative to the tool in the build tree as installed
# (PTHEAD_IMAGES_MODULE_DIR, set at the top).
add_library(pthead-calibrate-images MODULE images_module.cc)
target_link_libraries(pthead-calibrate-images PRIVATE pthead::calib_images pthead::report
                      nlohmann_json::nlohmann_json)
# Only the entry is exported; the static libraries inside stay the module's.
set_target_properties(pthead-calibrate-images PROPERTIES
  PREFIX "" CXX_VISIBILITY_PRESET hidden
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}/${PTHEAD_IMAGES_MODULE_DIR})
target_link_options(pthead-calibrate-images PRIVATE -Wl,--exclude-libs,ALL -Wl,--no-undefined)
pthead_warnings(pthead-calibrate-images)
install(TARGETS pthead-calibrate-images LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/pthead)

add_executable(pthead-calibrate pthead_calibrate.cc images_loader.cc)
target_link_libraries(pthead-calibrate PRIVATE pthead::calib CLI11::CLI11
                      nlohmann_json::nlohmann_json ${CMAKE_DL_LIBS})
target_compile_definitions(pthead-calibrate PRIVATE
  PTHEAD_IMAGES_MODULE="${PTHEAD_IMAGES_MODULE_DIR}/pthead-calibrate-images.so")
add_dependencies(pthead-calibrate pthead-calibrate-images)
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
