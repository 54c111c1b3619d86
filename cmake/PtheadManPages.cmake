# Manual pages for the installed programs, made from their --help and
# --version by help2man (with each subcommand's --help in a SUBCOMMANDS
# section, packaging/man-subcommands) and compressed with gzip -9n (Debian's policy, and
# reproducible). Skipped, saying so, without help2man (scripts/bootstrap
# installs it) and in sanitizer builds, which would run the programs under
# the sanitizers' runtimes at build time.
find_program(PTHEAD_HELP2MAN help2man)
if(NOT PTHEAD_HELP2MAN OR PTHEAD_SANITIZE)
  message(STATUS "pthead: no manual pages in this build (needs help2man, and no sanitizers)")
  return()
endif()

set(_pthead_man_pages)
# pthead_man_page(<target> <summary> [SUBCOMMANDS]): with SUBCOMMANDS, the
# page has a section of each subcommand's --help.
function(pthead_man_page target summary)
  set(page ${CMAKE_BINARY_DIR}/man/${target}.1)
  set(includes --include=${CMAKE_SOURCE_DIR}/packaging/man.h2m)
  set(subcommand_pages)
  if("SUBCOMMANDS" IN_LIST ARGN)
    set(subcommands ${CMAKE_BINARY_DIR}/man/${target}.subcommands.h2m)
    list(APPEND includes --include=${subcommands})
    set(subcommand_pages COMMAND sh ${CMAKE_SOURCE_DIR}/packaging/man-subcommands
                         $<TARGET_FILE:${target}> ${target} > ${subcommands})
  endif()
  # Make creates no output folders, as Ninja does: the command makes its own.
  add_custom_command(
    OUTPUT ${page}.gz
    COMMAND ${CMAKE_COMMAND} -E make_directory ${CMAKE_BINARY_DIR}/man
    ${subcommand_pages}
    COMMAND ${PTHEAD_HELP2MAN} --no-info --no-discard-stderr --section=1 "--name=${summary}"
            ${includes} --output=${page} $<TARGET_FILE:${target}>
    COMMAND ${PTHEAD_GZIP} -9nf ${page}
    DEPENDS ${target} ${CMAKE_SOURCE_DIR}/packaging/man.h2m
            ${CMAKE_SOURCE_DIR}/packaging/man-subcommands
    COMMENT "Generating the manual page of ${target}"
    VERBATIM)
  install(FILES ${page}.gz DESTINATION ${CMAKE_INSTALL_MANDIR}/man1)
  set(_pthead_man_pages ${_pthead_man_pages} ${page}.gz PARENT_SCOPE)
endfunction()

pthead_man_page(ptheadd "pan-tilt camera head daemon and calibrator")
pthead_man_page(ptheadctl "command-line client of ptheadd" SUBCOMMANDS)
pthead_man_page(pthead-calibrate "solve a pan-tilt camera calibration offline" SUBCOMMANDS)
pthead_man_page(pthead-synth "render a simulated head's capture session")
pthead_man_page(pthead-sim-ptu "simulated pan-tilt unit on a pseudo-terminal")
add_custom_target(pthead_man_pages ALL DEPENDS ${_pthead_man_pages})
