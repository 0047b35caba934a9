# decoder: pose and muscle solvers, the head model, the renderer, and the mbasic-decoder daemon.
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)
find_package(PkgConfig REQUIRED)
pkg_check_modules(EPOXY REQUIRED IMPORTED_TARGET epoxy)
find_package(glfw3 3.3 REQUIRED)
add_library(mbasic_decoder
  src/command_line.cpp
  src/framing.cpp
  src/head_look.cpp
  src/gl_context_egl.cpp
  src/gl_context_glfw.cpp
  src/renderer.cpp
  src/muscles.cpp
  src/neutral.cpp
  src/pose.cpp
  src/reconstruction.cpp
  src/speaker.cpp
  src/stream_player.cpp)
add_library(mbasic::decoder ALIAS mbasic_decoder)
target_include_directories(mbasic_decoder PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mbasic_decoder PUBLIC mbasic::common mbasic::protocol
                      PRIVATE Eigen3::Eigen PkgConfig::EPOXY glfw mbasic_warnings)
target_link_libraries(mbasic_decoder PUBLIC opencv_core PRIVATE opencv_imgproc opencv_imgcodecs)
target_include_directories(mbasic_decoder SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})

# The daemon's playout (jitter buffer, decoding, rendering) as a library of its own, for its tests.
add_library(mbasic_decoder_playout STATIC playout.cpp)
target_include_directories(mbasic_decoder_playout PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(mbasic_decoder_playout PUBLIC mbasic::decoder PRIVATE opencv_imgcodecs opencv_videoio mbasic_warnings)
add_executable(mbasic-decoder main.cpp daemon.cpp replay.cpp)
target_link_libraries(mbasic-decoder PRIVATE mbasic_decoder_playout mbasic::decoder mbasic::transport mbasic::transport_janus opencv_imgcodecs opencv_videoio mbasic_warnings)
add_subdirectory(web)
