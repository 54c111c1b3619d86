# pthead_base: the vocabulary every module shares (Result, Error, version).
# Header-only and free of third-party dependencies.
configure_file(version.h.in ${CMAKE_CURRENT_BINARY_DIR}/include/pthead/version.h @ONLY)
add_library(pthead_base INTERFACE)
add_library(pthead::base ALIAS pthead_base)
target_include_directories(pthead_base INTERFACE
  ${CMAKE_CURRENT_SOURCE_DIR}/include ${CMAKE_CURRENT_BINARY_DIR}/include)
