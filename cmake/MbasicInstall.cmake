# What `cmake --install` puts where, and the Debian package CPack makes of it (cpack -G DEB
# in the build folder; docs/running.md). Paths under the prefix are relative, so one build
# serves /usr/local (cmake --install) and /usr (the package); the configs go to /etc/mbasic
# wherever the prefix is, as the systemd units expect. The run-time data (the default head,
# the synthetic camera's scripts) goes to share/mbasic, found beside the binaries' bin folder
# (mbasic/common/data_dir.hpp); the common/ and encoder/ folders install it.
install(TARGETS mbasic-encoder mbasic-decoder mbasic-loopback RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT runtime)
install(FILES docs/encoder.example.toml DESTINATION /etc/mbasic RENAME encoder.toml COMPONENT runtime)
install(FILES docs/decoder.example.toml DESTINATION /etc/mbasic RENAME decoder.toml COMPONENT runtime)
install(FILES docs/systemd/mbasic-encoder.service docs/systemd/mbasic-decoder.service DESTINATION lib/systemd/system COMPONENT runtime)
# Wireshark's global Lua plugin folder (tshark -G folders) under a /usr prefix: Debian's is
# multiarch (lib/x86_64-linux-gnu/wireshark/plugins), whatever the prefix of this build.
if(CMAKE_LIBRARY_ARCHITECTURE)
  set(_wireshark_plugins lib/${CMAKE_LIBRARY_ARCHITECTURE}/wireshark/plugins)
else()
  set(_wireshark_plugins lib/wireshark/plugins)
endif()
install(FILES protocol/wireshark/mbasic.lua DESTINATION ${_wireshark_plugins} COMPONENT runtime)
install(FILES README.md docs/architecture.md docs/benchmarks.md docs/conventions.md docs/head-model.md docs/protocol.md docs/running.md
        DESTINATION ${CMAKE_INSTALL_DOCDIR} COMPONENT runtime)

# One package, mbasic: both daemons (a capture PC and a display machine differ only in which
# unit they enable). Its dependencies are the Debian libraries the binaries link, found by
# dpkg-shlibdeps, plus the dlib model and the eye cascade the extractors read.
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME mbasic)
set(CPACK_PACKAGE_VENDOR "the mbasic developers")
set(CPACK_PACKAGE_CONTACT "mbasic developers <mbasic@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "model-based analysis-synthesis facial video codec: encoder and decoder daemons")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_PACKAGE_DIRECTORY ${CMAKE_BINARY_DIR}/packages)
set(CPACK_STRIP_FILES ON)
set(CPACK_DEB_COMPONENT_INSTALL OFF)
set(CPACK_COMPONENTS_ALL runtime)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION video)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "libdlib-data, opencv-data")
# The configs are the administrator's once installed: dpkg keeps their edits on upgrade.
file(WRITE ${CMAKE_BINARY_DIR}/debian/conffiles "/etc/mbasic/encoder.toml\n/etc/mbasic/decoder.toml\n")
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA ${CMAKE_BINARY_DIR}/debian/conffiles)
include(CPack)
