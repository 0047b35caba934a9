# common: the shared vocabulary (feature points, geometry, camera, parameters, pose, errors).
configure_file(include/mbasic/common/version.hpp.in
               ${CMAKE_CURRENT_BINARY_DIR}/include/mbasic/common/version.hpp @ONLY)

add_library(mbasic_common
  src/camera.cpp
  src/data_dir.cpp
  src/face_model.cpp
  src/feature_points.cpp
  src/gaze.cpp
  src/head_annotation.cpp
  src/head_model.cpp
  src/json_file.cpp
  src/mesh_assimp.cpp
  src/mesh_io.cpp
  src/geometry.cpp
  src/params.cpp
  src/result.cpp
  src/vertex_error.cpp)
add_library(mbasic::common ALIAS mbasic_common)
target_include_directories(mbasic_common PUBLIC
  ${CMAKE_CURRENT_SOURCE_DIR}/include
  ${CMAKE_CURRENT_BINARY_DIR}/include)
find_package(CLI11 REQUIRED)
find_package(assimp REQUIRED)
target_link_libraries(mbasic_common
  PUBLIC glm::glm nlohmann_json::nlohmann_json CLI11::CLI11
  PRIVATE mbasic_warnings assimp::assimp)
# GLM: radians everywhere, and glm::dmat3 etc. without the experimental extensions.
target_compile_definitions(mbasic_common PUBLIC GLM_FORCE_RADIANS GLM_FORCE_SILENT_WARNINGS)

# The default head mesh: CGAL's head.off, extracted from Debian's libcgal-demo at build
# time (not committed). The annotation that goes with it is committed in data/.
set(MBASIC_CGAL_DATA "/usr/share/doc/libcgal-demo/data.tar.gz" CACHE FILEPATH "CGAL demo data archive")
if(NOT EXISTS "${MBASIC_CGAL_DATA}")
  message(FATAL_ERROR "${MBASIC_CGAL_DATA} is missing: install the Debian package libcgal-demo (./mbasic.sh does)")
endif()
# The build tree's data folder has the installed layout (mbasic/common/data_dir.hpp).
set(MBASIC_BUILD_DATA_DIR "${CMAKE_BINARY_DIR}/share/mbasic" CACHE INTERNAL "")
set(MBASIC_HEAD_MESH "${MBASIC_BUILD_DATA_DIR}/head.off")
set(MBASIC_HEAD_ANNOTATION "${MBASIC_BUILD_DATA_DIR}/cgal_head.annotation.json")
add_custom_command(
  OUTPUT "${MBASIC_HEAD_MESH}"
  COMMAND ${CMAKE_COMMAND} -E make_directory "${CMAKE_BINARY_DIR}/data/cgal" "${MBASIC_BUILD_DATA_DIR}"
  COMMAND tar -xzf "${MBASIC_CGAL_DATA}" -C "${CMAKE_BINARY_DIR}/data/cgal" data/meshes/head.off
  COMMAND ${CMAKE_COMMAND} -E copy "${CMAKE_BINARY_DIR}/data/cgal/data/meshes/head.off" "${MBASIC_HEAD_MESH}"
  DEPENDS "${MBASIC_CGAL_DATA}"
  COMMENT "Extracting CGAL's head.off")
add_custom_command(
  OUTPUT "${MBASIC_HEAD_ANNOTATION}"
  COMMAND ${CMAKE_COMMAND} -E copy "${CMAKE_CURRENT_SOURCE_DIR}/data/cgal_head.annotation.json" "${MBASIC_HEAD_ANNOTATION}"
  DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/data/cgal_head.annotation.json")
# The default head: MakeHuman's (BSD-3-clause), from Debian's assimp-testmodels, copied at
# build time (not committed), with its committed annotation.
set(MBASIC_MAKEHUMAN_ZAE "/usr/share/assimp/models/Collada/human.zae" CACHE FILEPATH "MakeHuman's head and body (COLLADA, zipped)")
if(NOT EXISTS "${MBASIC_MAKEHUMAN_ZAE}")
  message(FATAL_ERROR "${MBASIC_MAKEHUMAN_ZAE} is missing: install the Debian package assimp-testmodels (./mbasic.sh does)")
endif()
set(MBASIC_MAKEHUMAN_MESH "${MBASIC_BUILD_DATA_DIR}/makehuman_head.zae")
set(MBASIC_MAKEHUMAN_ANNOTATION "${MBASIC_BUILD_DATA_DIR}/makehuman_head.annotation.json")
add_custom_command(
  OUTPUT "${MBASIC_MAKEHUMAN_MESH}"
  COMMAND ${CMAKE_COMMAND} -E make_directory "${MBASIC_BUILD_DATA_DIR}"
  COMMAND ${CMAKE_COMMAND} -E copy "${MBASIC_MAKEHUMAN_ZAE}" "${MBASIC_MAKEHUMAN_MESH}"
  DEPENDS "${MBASIC_MAKEHUMAN_ZAE}")
add_custom_command(
  OUTPUT "${MBASIC_MAKEHUMAN_ANNOTATION}"
  COMMAND ${CMAKE_COMMAND} -E copy "${CMAKE_CURRENT_SOURCE_DIR}/data/makehuman_head.annotation.json" "${MBASIC_MAKEHUMAN_ANNOTATION}"
  DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/data/makehuman_head.annotation.json")
add_custom_target(mbasic_head_mesh ALL DEPENDS "${MBASIC_HEAD_MESH}" "${MBASIC_HEAD_ANNOTATION}"
  "${MBASIC_MAKEHUMAN_MESH}" "${MBASIC_MAKEHUMAN_ANNOTATION}")
add_dependencies(mbasic_common mbasic_head_mesh)
install(FILES "${MBASIC_HEAD_MESH}" "${MBASIC_HEAD_ANNOTATION}" "${MBASIC_MAKEHUMAN_MESH}" "${MBASIC_MAKEHUMAN_ANNOTATION}"
  DESTINATION ${CMAKE_INSTALL_DATADIR}/mbasic COMPONENT runtime)
