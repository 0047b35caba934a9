# encoder: frame sources, the feature point analyzer, and the mbasic-encoder daemon.
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio dnn calib3d)
find_package(PkgConfig REQUIRED)
pkg_check_modules(SODIUM REQUIRED IMPORTED_TARGET libsodium)
# dlib (Debian's libdlib-dev): its pkg-config file lists libraries as link flags, which land
# before the objects; name them as libraries instead. Its shape predictor calls LAPACK.
find_library(DLIB_LIBRARY dlib REQUIRED)
find_library(LAPACK_LIBRARY lapack REQUIRED)
find_library(BLAS_LIBRARY blas REQUIRED)
find_package(Threads REQUIRED)
add_library(mbasic_encoder
  src/analyzer.cpp
  src/camera_intrinsics.cpp
  src/command_line.cpp
  src/dlib_extractor.cpp
  src/frame_source.cpp
  src/mesh/blazeface.cpp
  src/mesh/crop.cpp
  src/mesh/eyes.cpp
  src/mesh/extractor.cpp
  src/mesh/mapping.cpp
  src/one_euro.cpp
  src/resizing_extractor.cpp
  src/pfpe/blobs.cpp
  src/pfpe/brows_eyes.cpp
  src/pfpe/colour.cpp
  src/pfpe/detect.cpp
  src/pfpe/extractor.cpp
  src/pfpe/nose_mouth.cpp
  src/pfpe/points.cpp
  src/synthetic_camera.cpp
  src/v4l2_source.cpp)
add_library(mbasic::encoder ALIAS mbasic_encoder)
target_include_directories(mbasic_encoder PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# The synthetic camera draws with the decoder's renderer: one renderer for both sides.
target_link_libraries(mbasic_encoder PUBLIC mbasic::common mbasic::protocol mbasic::decoder
                      opencv_core opencv_imgproc opencv_objdetect opencv_imgcodecs opencv_videoio
                      PRIVATE opencv_dnn opencv_calib3d PkgConfig::SODIUM ${DLIB_LIBRARY} ${LAPACK_LIBRARY} ${BLAS_LIBRARY} Threads::Threads mbasic_warnings)
# The synthetic camera's scripts, in the build tree's data folder and installed.
set(_scripts asymmetry blink expressions gaze head-turn talk)
set(_script_copies)
foreach(s IN LISTS _scripts)
  set(_to "${MBASIC_BUILD_DATA_DIR}/scripts/${s}.json")
  add_custom_command(OUTPUT "${_to}" COMMAND ${CMAKE_COMMAND} -E copy "${CMAKE_CURRENT_SOURCE_DIR}/data/scripts/${s}.json" "${_to}"
                     DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/data/scripts/${s}.json")
  list(APPEND _script_copies "${_to}")
endforeach()
add_custom_target(mbasic_scripts ALL DEPENDS ${_script_copies})
add_dependencies(mbasic_encoder mbasic_scripts)
install(FILES ${_script_copies} DESTINATION ${CMAKE_INSTALL_DATADIR}/mbasic/scripts COMPONENT runtime)

include(models/models.cmake)
add_dependencies(mbasic_encoder mbasic_models)

add_executable(mbasic-encoder main.cpp daemon.cpp stages/network.cpp stages/analysis.cpp stages/calibration.cpp stages/roster.cpp
               stages/sending.cpp stages/frame_loop.cpp)
target_link_libraries(mbasic-encoder PRIVATE mbasic::encoder mbasic::transport opencv_imgproc opencv_imgcodecs mbasic_warnings)
