# The Debian package (scripts/package): `cpack -G DEB` in a build configured
# with CMAKE_INSTALL_PREFIX=/usr. Its dependencies come from dpkg-shlibdeps;
# the config under /etc/pthead is a conffile; packaging/ holds the
# maintainer scripts, the copyright file and the changelog.
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME pthead)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_CONTACT "pthead developers <pthead@users.noreply.github.com>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "pan-tilt camera head daemon and calibrator")
set(CPACK_PACKAGE_DESCRIPTION "pthead drives a stepper-motor pan-tilt camera head (FLIR/Directed Perception
PTU over a serial line; V4L2, GigE Vision and USB3 Vision cameras) and
calibrates the camera on it by the method of Yang and Illingworth (BMVC
1994): intrinsics, hand-eye and camera-to-world transforms with their
uncertainties. ptheadd runs as a systemd service and talks JSON-RPC over a
Unix socket; ptheadctl is its client and pthead-calibrate the offline solver.")
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_PACKAGE_PRIORITY optional)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "systemd")
set(CPACK_STRIP_FILES ON)
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION ON)
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
    ${CMAKE_SOURCE_DIR}/packaging/postinst ${CMAKE_SOURCE_DIR}/packaging/prerm
    ${CMAKE_SOURCE_DIR}/packaging/postrm ${CMAKE_BINARY_DIR}/packaging/conffiles)
file(WRITE ${CMAKE_BINARY_DIR}/packaging/conffiles "${CMAKE_INSTALL_FULL_SYSCONFDIR}/pthead/ptheadd.json\n")

# What Debian wants beside the docs: the copyright file, and the changelog
# compressed with gzip -9n (reproducible).
install(FILES ${CMAKE_SOURCE_DIR}/packaging/copyright DESTINATION ${CMAKE_INSTALL_DOCDIR})
find_program(PTHEAD_GZIP gzip REQUIRED)
add_custom_command(OUTPUT ${CMAKE_BINARY_DIR}/packaging/changelog.gz
                   COMMAND ${PTHEAD_GZIP} -9nc ${CMAKE_SOURCE_DIR}/packaging/changelog >
                           ${CMAKE_BINARY_DIR}/packaging/changelog.gz
                   DEPENDS ${CMAKE_SOURCE_DIR}/packaging/changelog)
add_custom_target(pthead_changelog ALL DEPENDS ${CMAKE_BINARY_DIR}/packaging/changelog.gz)
install(FILES ${CMAKE_BINARY_DIR}/packaging/changelog.gz DESTINATION ${CMAKE_INSTALL_DOCDIR})
include(PtheadManPages)
include(CPack)
