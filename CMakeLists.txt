cmake_minimum_required(VERSION 3.25)
project(mbasic VERSION 0.1.0 LANGUAGES C CXX
        DESCRIPTION "Model-based analysis-synthesis facial video codec")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

# Every binary (daemons, tools, tests, benchmarks) lands in build/bin.
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

option(MBASIC_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer (no recovery)" OFF)
option(MBASIC_FUZZ "Build libFuzzer targets (needs clang)" OFF)
option(MBASIC_BENCH "Build mbasic-bench and its smoke tests" ON)
option(MBASIC_WERROR "Treat warnings as errors" ON)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_SOURCE_DIR}/cmake)
include(GNUInstallDirs)
include(MbasicWarnings)
include(MbasicSanitizers)

find_package(glm REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(GTest REQUIRED)
find_package(benchmark REQUIRED)

enable_testing()

add_subdirectory(common)
add_subdirectory(protocol)
add_subdirectory(encoder)
add_subdirectory(decoder)
add_subdirectory(tests)
include(MbasicInstall)
