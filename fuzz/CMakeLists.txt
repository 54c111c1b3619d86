# libFuzzer targets (clang only): configure with
#   CC=clang CXX=clang++ cmake -S . -B build-fuzz -DPTHEAD_FUZZ=ON -DPTHEAD_SANITIZE=address,undefined
# and run them with scripts/fuzz (docs/development.md).
function(pthead_fuzzer name)
  cmake_parse_arguments(F "" "" "SOURCES;LIBS;DEFINES" ${ARGN})
  add_executable(${name} ${F_SOURCES})
  target_link_libraries(${name} PRIVATE ${F_LIBS})
  target_compile_definitions(${name} PRIVATE ${F_DEFINES})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
endfunction()

pthead_fuzzer(fuzz_jsonrpc SOURCES fuzz_jsonrpc.cc LIBS pthead::protocol)
pthead_fuzzer(fuzz_dispatch SOURCES fuzz_dispatch.cc LIBS pthead::daemon)
pthead_fuzzer(fuzz_session SOURCES fuzz_files.cc LIBS pthead::calib)
pthead_fuzzer(fuzz_config SOURCES fuzz_files.cc LIBS pthead::daemon DEFINES FUZZ_CONFIG)
pthead_fuzzer(fuzz_ptu_reply SOURCES fuzz_ptu_reply.cc LIBS pthead::drivers)
pthead_fuzzer(fuzz_image SOURCES fuzz_image.cc LIBS pthead::image)
