# The systemd units, sysusers file and example config, installed by
# `cmake --install`. A second copy whose ExecStart is the build's ptheadd
# lets tests/systemd check the units with systemd-analyze.
function(pthead_configure_units out_dir bindir sysconfdir)
  set(CMAKE_INSTALL_FULL_BINDIR ${bindir})
  set(CMAKE_INSTALL_FULL_SYSCONFDIR ${sysconfdir})
  configure_file(ptheadd.service.in ${out_dir}/ptheadd.service @ONLY)
  configure_file(ptheadd.socket.in ${out_dir}/ptheadd.socket @ONLY)
  configure_file(pthead-check.service.in ${out_dir}/pthead-check.service @ONLY)
  configure_file(pthead-check.timer.in ${out_dir}/pthead-check.timer @ONLY)
endfunction()

pthead_configure_units(${CMAKE_CURRENT_BINARY_DIR}/install ${CMAKE_INSTALL_FULL_BINDIR}
                       ${CMAKE_INSTALL_FULL_SYSCONFDIR})
pthead_configure_units(${CMAKE_CURRENT_BINARY_DIR}/test ${CMAKE_BINARY_DIR}/bin
                       ${CMAKE_INSTALL_FULL_SYSCONFDIR})

set(PTHEAD_SYSTEMD_UNIT_DIR lib/systemd/system CACHE STRING "Where the units go, under the prefix")
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/install/ptheadd.service
              ${CMAKE_CURRENT_BINARY_DIR}/install/ptheadd.socket
              ${CMAKE_CURRENT_BINARY_DIR}/install/pthead-check.service
              ${CMAKE_CURRENT_BINARY_DIR}/install/pthead-check.timer
        DESTINATION ${PTHEAD_SYSTEMD_UNIT_DIR})
install(FILES pthead.sysusers DESTINATION lib/sysusers.d RENAME pthead.conf)
install(FILES ${CMAKE_SOURCE_DIR}/config/ptheadd.json DESTINATION ${CMAKE_INSTALL_FULL_SYSCONFDIR}/pthead)
install(FILES ${CMAKE_SOURCE_DIR}/config/sim-head.json ${CMAKE_SOURCE_DIR}/config/sim-serial.json
              ${CMAKE_SOURCE_DIR}/config/sim-scene-near.json ${CMAKE_SOURCE_DIR}/config/sim-scene-far.json
        DESTINATION ${CMAKE_INSTALL_DATADIR}/pthead)
# The units' Documentation= names the installed docs.
install(DIRECTORY ${CMAKE_SOURCE_DIR}/docs/ DESTINATION ${CMAKE_INSTALL_DOCDIR} FILES_MATCHING
        PATTERN "*.md")
install(FILES ${CMAKE_SOURCE_DIR}/README.md DESTINATION ${CMAKE_INSTALL_DOCDIR})
