# Compiler settings shared by every pthead target.

# Sanitizers apply to the whole build (third-party headers included) so that
# instrumented and uninstrumented code never mix inside one binary.
if(PTHEAD_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "PTHEAD_FUZZ needs clang (libFuzzer): configure with "
                        "CC=clang CXX=clang++ (Debian packages clang, libclang-rt-14-dev)")
  endif()
  # Coverage for libFuzzer in all of our code; fuzz/ links the driver.
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

if(PTHEAD_SANITIZE)
  string(REPLACE "," ";" _pthead_sanitizers "${PTHEAD_SANITIZE}")
  foreach(_s IN LISTS _pthead_sanitizers)
    if(NOT _s MATCHES "^(address|undefined|thread|leak)$")
      message(FATAL_ERROR "PTHEAD_SANITIZE: unknown sanitizer '${_s}' "
                          "(use address, undefined, thread or leak)")
    endif()
  endforeach()
  add_compile_options(-fsanitize=${PTHEAD_SANITIZE} -fno-omit-frame-pointer
                      -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${PTHEAD_SANITIZE})
  if("thread" IN_LIST _pthead_sanitizers AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    # GCC warns that TSan does not model atomic_thread_fence, which asio's
    # handler allocator uses; the warning is about asio, not our code.
    add_compile_options(-Wno-tsan)
  endif()
  # Under AddressSanitizer Eigen switches to its own aligned allocation, while
  # Debian's (uninstrumented) Ceres allocates Eigen objects with malloc: keep
  # the two in agreement, or objects crossing the boundary are freed wrongly.
  # (glibc's malloc aligns to 16 bytes, all that Eigen's SSE code needs.)
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
endif()

# pthead_module(<target>) applies the project's warning policy to one of our
# own targets (never to third-party code).
function(pthead_warnings target)
  target_compile_options(${target} PRIVATE
    -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wsign-conversion
    -Wnon-virtual-dtor -Wold-style-cast -Woverloaded-virtual)
  # GCC 12 at -O3 (Release) warns falsely inside libstdc++ on
  # operator+(const char*, std::string&&) (GCC bug 105651).
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
    target_compile_options(${target} PRIVATE $<$<CONFIG:Release>:-Wno-restrict>)
  endif()
  if(PTHEAD_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()
