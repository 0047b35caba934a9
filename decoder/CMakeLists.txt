# decoder: pose and muscle solvers, the head model, the renderer, and the mbasic-decoder daemon.
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
add_library(mbasic_decoder
  src/command_line.cpp
  src/muscles.cpp
  src/pose.cpp
  src/speaker.cpp)
add_library(mbasic::decoder ALIAS mbasic_decoder)
target_include_directories(mbasic_decoder PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(mbasic_decoder PUBLIC mbasic::common mbasic::protocol
                      PRIVATE Eigen3::Eigen mbasic_warnings)

add_executable(mbasic-decoder main.cpp)
target_link_libraries(mbasic-decoder PRIVATE mbasic::decoder mbasic_warnings)
