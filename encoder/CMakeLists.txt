# encoder: frame sources, the feature point analyzer, and the mbasic-encoder daemon.
add_library(mbasic_encoder
  src/command_line.cpp
  src/synthetic_camera.cpp)
add_library(mbasic::encoder ALIAS mbasic_encoder)
target_include_directories(mbasic_encoder PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# The synthetic camera draws with the decoder's renderer: one renderer for both sides.
target_link_libraries(mbasic_encoder PUBLIC mbasic::common mbasic::protocol mbasic::decoder
                      PRIVATE mbasic_warnings)
target_compile_definitions(mbasic_encoder PRIVATE MBASIC_SCRIPT_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data/scripts")

add_executable(mbasic-encoder main.cpp)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
target_link_libraries(mbasic-encoder PRIVATE mbasic::encoder opencv_imgproc opencv_imgcodecs mbasic_warnings)
