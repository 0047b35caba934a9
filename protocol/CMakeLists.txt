# protocol: the pure parameter codec (bytes in, structs out). Knows no sockets, no clock.
add_library(mbasic_protocol
  src/arithmetic_coder.cpp
  src/bit_io.cpp
  src/control.cpp
  src/control_session.cpp
  src/description.cpp
  src/frame_codec.cpp
  src/rate_control.cpp
  src/rtp.cpp
  src/secure.cpp)
add_library(mbasic::protocol ALIAS mbasic_protocol)
target_include_directories(mbasic_protocol PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
find_package(PkgConfig REQUIRED)
pkg_check_modules(SODIUM REQUIRED IMPORTED_TARGET GLOBAL libsodium)
target_link_libraries(mbasic_protocol PUBLIC mbasic::common PRIVATE PkgConfig::SODIUM mbasic_warnings)
# protocol/portable: libsodium's few primitives written out, and shim/sodium.h, which puts them
# under libsodium's names for a build that has no libsodium (the browser viewer's WebAssembly,
# decoder/web/, takes both from here: MBASIC_PORTABLE_SHIM_DIR). Natively only its test links it.
add_library(mbasic_portable_crypto STATIC portable/portable_crypto.cpp)
target_include_directories(mbasic_portable_crypto PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/portable)
set_target_properties(mbasic_portable_crypto PROPERTIES MBASIC_PORTABLE_SHIM_DIR ${CMAKE_CURRENT_SOURCE_DIR}/portable/shim)
target_link_libraries(mbasic_portable_crypto PRIVATE mbasic_warnings)
# GCC 12 reports false "maybe uninitialized" warnings when variants of aggregates move
# (a known false positive of that compiler); the rest of the warning set stays on.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set_source_files_properties(src/control_session.cpp PROPERTIES COMPILE_OPTIONS -Wno-maybe-uninitialized)
endif()

# protocol/transport: the Asio glue that moves the codec's bytes (UDP media, TCP control).
# A separate target, so that the codec itself stays free of sockets.
find_package(Boost 1.74 REQUIRED)
find_package(Threads REQUIRED)
find_library(PCAP_LIBRARY pcap REQUIRED)
add_library(mbasic_transport
  transport/src/address.cpp
  transport/src/capture.cpp
  transport/src/control_channel.cpp
  transport/src/media_socket.cpp)
add_library(mbasic::transport ALIAS mbasic_transport)
target_include_directories(mbasic_transport PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/transport/include)
target_link_libraries(mbasic_transport PUBLIC mbasic::protocol Boost::headers Threads::Threads
                      PRIVATE ${PCAP_LIBRARY} mbasic_warnings)
target_compile_definitions(mbasic_transport PUBLIC BOOST_ASIO_NO_DEPRECATED)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set_source_files_properties(transport/src/control_channel.cpp PROPERTIES COMPILE_OPTIONS -Wno-maybe-uninitialized)
endif()

# protocol/transport's Janus viewer (webrtcbin, Janus's HTTP API): its own target, so only the
# decoder links GStreamer.
pkg_check_modules(GST_WEBRTC REQUIRED IMPORTED_TARGET gstreamer-webrtc-1.0 gstreamer-sdp-1.0 gstreamer-1.0)
add_library(mbasic_transport_janus
  transport/src/janus_api.cpp
  transport/src/janus_receiver.cpp)
add_library(mbasic::transport_janus ALIAS mbasic_transport_janus)
target_include_directories(mbasic_transport_janus PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/transport/include)
target_link_libraries(mbasic_transport_janus PUBLIC mbasic::common Boost::headers Threads::Threads nlohmann_json::nlohmann_json
                      PRIVATE PkgConfig::GST_WEBRTC mbasic_warnings)
target_compile_definitions(mbasic_transport_janus PUBLIC BOOST_ASIO_NO_DEPRECATED)
# GCC 12 reports false "maybe uninitialized" warnings inside Boost.Beast's HTTP parser (its
# optional content length) in the sanitizer build; the rest of the warning set stays on.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set_source_files_properties(transport/src/janus_api.cpp PROPERTIES COMPILE_OPTIONS -Wno-maybe-uninitialized)
endif()
