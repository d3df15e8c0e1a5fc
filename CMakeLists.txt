cmake_minimum_required(VERSION 3.20)
project(sunshift VERSION 0.1.0 LANGUAGES CXX)

# Release by default: the pipeline is numerics-heavy and tests run the real thing.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(SUNSHIFT_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(SUNSHIFT_WERROR "Treat warnings as errors" OFF)
option(SUNSHIFT_BUILD_TESTS "Build the GoogleTest unit tests and register all tests with CTest" ON)
option(SUNSHIFT_FUZZ "Build only the libFuzzer targets (clang; preset \"fuzz\", scripts/test-fuzz.sh)" OFF)

add_compile_options(-Wall -Wextra -Wpedantic -Wshadow -Wno-unused-parameter)
if(SUNSHIFT_WERROR)
  add_compile_options(-Werror)
endif()
if(SUNSHIFT_SANITIZE)
  # float-cast-overflow (e.g. int(NaN)) is not part of GCC's "undefined" group: ask for it.
  # -fno-sanitize-recover: every UBSan finding stops the process, so it fails the test that hit it.
  add_compile_options(-fsanitize=address,undefined,float-cast-overflow -fno-omit-frame-pointer
                      -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined,float-cast-overflow)
endif()

# Blender embeds the system Python 3.11: build the module for /usr/bin/python3, never a pyenv shim.
if(NOT DEFINED Python_EXECUTABLE)
  set(Python_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development)
find_package(pybind11 CONFIG REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(embree 3 REQUIRED)
find_package(TBB REQUIRED)
find_package(OpenEXR REQUIRED)
find_package(assimp REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
# OIIO's CMake config is broken on Debian 12 (TOOLCHAIN.md): use pkg-config.
pkg_check_modules(OIIO REQUIRED IMPORTED_TARGET OpenImageIO)

if(SUNSHIFT_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()

if(SUNSHIFT_FUZZ)
  # Only the fuzz targets: no clang-built module may land in blender_addon/sunshift/.
  add_subdirectory(native/fuzz)
  return()
endif()

add_subdirectory(native)
if(SUNSHIFT_SANITIZE)
  # The sanitized module only loads with libasan preloaded (scripts/test-asan.sh): keep it out of
  # blender_addon/sunshift/, where it would replace the release module Blender and ctest load; the
  # ASan tests use an overlay of the source tree instead (tests/CMakeLists.txt).
  set_target_properties(_native PROPERTIES
                        LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/overlay/blender_addon/sunshift)
endif()

if(SUNSHIFT_BUILD_TESTS)
  add_subdirectory(tests)
endif()
