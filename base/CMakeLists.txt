# pthead_base: the vocabulary every module shares: Result and Error, the
# version, files written whole and read only when regular, and the checks a
# JSON text gets beyond nlohmann's parser, and the JSON readers that name
# what is wrong by its path (json_io). Depends on nothing of ours.
configure_file(version.h.in ${CMAKE_CURRENT_BINARY_DIR}/include/pthead/version.h @ONLY)
add_library(pthead_base src/files.cc src/json_io.cc src/json_text.cc)
add_library(pthead::base ALIAS pthead_base)
target_include_directories(pthead_base PUBLIC
  ${CMAKE_CURRENT_SOURCE_DIR}/include ${CMAKE_CURRENT_BINARY_DIR}/include)
target_link_libraries(pthead_base PUBLIC nlohmann_json::nlohmann_json)
pthead_warnings(pthead_base)
