# The browser viewer (docs/architecture.md): its decoder natively (its tests, and the head's
# export), and compiled to WebAssembly with Debian's emscripten into the data folder's web/
# beside the page, Debian's janus.js and the head.
add_library(mbasic_web_viewer STATIC web_head.cpp web_viewer.cpp)
target_include_directories(mbasic_web_viewer PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(mbasic_web_viewer PUBLIC mbasic::decoder PRIVATE mbasic_warnings)
add_executable(mbasic-web-head export_head_main.cpp)
target_link_libraries(mbasic-web-head PRIVATE mbasic_web_viewer mbasic_warnings)

find_program(MBASIC_EMCC emcc)
if(NOT MBASIC_EMCC)
  message(FATAL_ERROR "emcc is missing: install the Debian package emscripten (./mbasic.sh does)")
endif()
set(MBASIC_JANUS_JS "/usr/share/javascript/janus-gateway/janus.js" CACHE FILEPATH "Debian's janus.js (libjs-janus-gateway)")
set(MBASIC_ADAPTER_JS "/usr/share/javascript/webrtc-adapter/adapter.min.js" CACHE FILEPATH "Debian's webrtc-adapter (libjs-webrtc-adapter)")
foreach(f ${MBASIC_JANUS_JS} ${MBASIC_ADAPTER_JS})
  if(NOT EXISTS ${f})
    message(FATAL_ERROR "${f} is missing: install the Debian packages libjs-janus-gateway and libjs-webrtc-adapter (./mbasic.sh does)")
  endif()
endforeach()

set(web_out ${MBASIC_BUILD_DATA_DIR}/web)
# protocol/ without libsodium: its portable crypto, and the shim that stands in for <sodium.h>.
get_target_property(portable_dir mbasic_portable_crypto INTERFACE_INCLUDE_DIRECTORIES)
get_target_property(portable_shim mbasic_portable_crypto MBASIC_PORTABLE_SHIM_DIR)
set(src ${PROJECT_SOURCE_DIR})
set(web_sources
  ${src}/common/src/camera.cpp ${src}/common/src/data_dir.cpp ${src}/common/src/face_model.cpp ${src}/common/src/feature_points.cpp
  ${src}/common/src/gaze.cpp
  ${src}/common/src/geometry.cpp ${src}/common/src/head_annotation.cpp ${src}/common/src/head_model.cpp ${src}/common/src/json_file.cpp
  ${src}/common/src/mesh_io.cpp ${src}/common/src/params.cpp ${src}/common/src/result.cpp
  ${src}/protocol/src/arithmetic_coder.cpp ${src}/protocol/src/bit_io.cpp ${src}/protocol/src/control.cpp
  ${src}/protocol/src/description.cpp ${src}/protocol/src/frame_codec.cpp ${src}/protocol/src/rtp.cpp ${src}/protocol/src/secure.cpp
  ${portable_dir}/portable_crypto.cpp
  ${src}/decoder/src/framing.cpp ${src}/decoder/src/head_look.cpp ${src}/decoder/src/muscles.cpp ${src}/decoder/src/neutral.cpp ${src}/decoder/src/pose.cpp
  ${src}/decoder/src/reconstruction.cpp ${src}/decoder/src/stream_player.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/web_head.cpp ${CMAKE_CURRENT_SOURCE_DIR}/web_viewer.cpp ${CMAKE_CURRENT_SOURCE_DIR}/wasm_api.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/mesh_parts_unavailable.cpp)
# Only the header-only libraries the code needs, not all of /usr/include (glibc's headers are
# not emscripten's).
set(web_include ${CMAKE_CURRENT_BINARY_DIR}/include)
file(MAKE_DIRECTORY ${web_include})
file(CREATE_LINK /usr/include/glm ${web_include}/glm SYMBOLIC)
file(CREATE_LINK /usr/include/nlohmann ${web_include}/nlohmann SYMBOLIC)
set(web_flags -std=c++20 -O2 -DNDEBUG -DGLM_FORCE_RADIANS -DGLM_FORCE_SILENT_WARNINGS -fexceptions
  -I${portable_shim} -I${portable_dir} -I${CMAKE_CURRENT_SOURCE_DIR} -I${src}/common/include -I${CMAKE_BINARY_DIR}/common/include
  -I${src}/protocol/include -I${src}/decoder/include -isystem ${web_include} -isystem /usr/include/eigen3)
set(web_link -sMODULARIZE=1 -sEXPORT_NAME=createMbasicViewer -sENVIRONMENT=web -sALLOW_MEMORY_GROWTH=1
  -sEXPORTED_RUNTIME_METHODS=UTF8ToString,stringToUTF8,lengthBytesUTF8 -sEXPORTED_FUNCTIONS=_malloc,_free)
add_custom_command(
  OUTPUT ${web_out}/mbasic_viewer.js ${web_out}/mbasic_viewer.wasm
  COMMAND ${CMAKE_COMMAND} -E make_directory ${web_out}
  COMMAND ${CMAKE_COMMAND} -E env NODE_PATH=/usr/share/nodejs ${MBASIC_EMCC} ${web_flags} ${web_sources} ${web_link}
          -o ${web_out}/mbasic_viewer.js
  DEPENDS ${web_sources}
  COMMENT "Building the browser viewer's WebAssembly (emcc)"
  VERBATIM)
set(web_page index.html viewer.js serve.py)
set(web_copies)
foreach(f ${web_page})
  add_custom_command(OUTPUT ${web_out}/${f} COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/${f} ${web_out}/${f}
                     DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${f})
  list(APPEND web_copies ${web_out}/${f})
endforeach()
add_custom_command(OUTPUT ${web_out}/janus.js ${web_out}/adapter.min.js
  COMMAND ${CMAKE_COMMAND} -E copy ${MBASIC_JANUS_JS} ${web_out}/janus.js
  COMMAND ${CMAKE_COMMAND} -E copy ${MBASIC_ADAPTER_JS} ${web_out}/adapter.min.js
  DEPENDS ${MBASIC_JANUS_JS} ${MBASIC_ADAPTER_JS})
add_custom_command(OUTPUT ${web_out}/head.obj ${web_out}/head.annotation.json
  COMMAND ${CMAKE_COMMAND} -E make_directory ${web_out}
  COMMAND mbasic-web-head ${web_out}
  DEPENDS mbasic-web-head
  COMMENT "Writing the browser viewer's head")
add_custom_target(mbasic_web ALL DEPENDS ${web_out}/mbasic_viewer.js ${web_copies} ${web_out}/janus.js ${web_out}/head.obj)
# Installed: the page a web server serves (share/mbasic/web), serve.py the demo's server.
install(DIRECTORY ${web_out}/ DESTINATION ${CMAKE_INSTALL_DATADIR}/mbasic/web COMPONENT runtime
        FILE_PERMISSIONS OWNER_READ OWNER_WRITE GROUP_READ WORLD_READ PATTERN serve.py EXCLUDE)
install(PROGRAMS serve.py DESTINATION ${CMAKE_INSTALL_DATADIR}/mbasic/web COMPONENT runtime)
