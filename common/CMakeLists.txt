# common: the shared vocabulary (feature points, geometry, camera, parameters, pose, errors).
configure_file(include/mbasic/common/version.hpp.in
               ${CMAKE_CURRENT_BINARY_DIR}/include/mbasic/common/version.hpp @ONLY)

add_library(mbasic_common
  src/camera.cpp
  src/feature_points.cpp
  src/geometry.cpp
  src/params.cpp
  src/result.cpp)
add_library(mbasic::common ALIAS mbasic_common)
target_include_directories(mbasic_common PUBLIC
  ${CMAKE_CURRENT_SOURCE_DIR}/include
  ${CMAKE_CURRENT_BINARY_DIR}/include)
find_package(CLI11 REQUIRED)
target_link_libraries(mbasic_common
  PUBLIC glm::glm nlohmann_json::nlohmann_json CLI11::CLI11
  PRIVATE mbasic_warnings)
# GLM: radians everywhere, and glm::dmat3 etc. without the experimental extensions.
target_compile_definitions(mbasic_common PUBLIC GLM_FORCE_RADIANS GLM_FORCE_SILENT_WARNINGS)
