# encoder: frame sources, the feature point analyzer, and the mbasic-encoder daemon.
add_library(mbasic_encoder
  src/command_line.cpp)
add_library(mbasic::encoder ALIAS mbasic_encoder)
target_include_directories(mbasic_encoder PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mbasic_encoder PUBLIC mbasic::common mbasic::protocol
                      PRIVATE mbasic_warnings)

add_executable(mbasic-encoder main.cpp)
target_link_libraries(mbasic-encoder PRIVATE mbasic::encoder mbasic_warnings)
