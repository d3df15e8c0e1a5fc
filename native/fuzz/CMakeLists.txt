# libFuzzer targets for the input loaders (README "Reliability"): built only by the "fuzz" preset
# (clang, build-fuzz/, SUNSHIFT_FUZZ=ON), run by scripts/test-fuzz.sh. The loaders and what they
# need are compiled here again with coverage instrumentation + ASan + UBSan; the system libraries
# (Assimp, OpenImageIO, nlohmann-json is header-only) are not instrumented.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "SUNSHIFT_FUZZ needs clang (libFuzzer): configure with the \"fuzz\" preset")
endif()

set(src ${PROJECT_SOURCE_DIR}/native/src)
set(SUNSHIFT_FUZZ_SANITIZERS address,undefined,float-cast-overflow)
add_library(sunshift_fuzz_io STATIC
  ${src}/geometry/camera.cc ${src}/geometry/mesh.cc
  ${src}/io/atomic_file.cc ${src}/io/colmap.cc ${src}/io/image_io.cc ${src}/io/mesh_io.cc
  ${src}/io/scene.cc ${src}/lighting/solar_position.cc inputs.cc)
target_include_directories(sunshift_fuzz_io PUBLIC ${src} ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(sunshift_fuzz_io PUBLIC SUNSHIFT_VERSION="${PROJECT_VERSION}")
target_compile_options(sunshift_fuzz_io PUBLIC -fsanitize=fuzzer-no-link,${SUNSHIFT_FUZZ_SANITIZERS}
                       -fno-sanitize-recover=all -fno-omit-frame-pointer)
target_link_libraries(sunshift_fuzz_io
  PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE PkgConfig::OIIO OpenEXR::OpenEXR assimp::assimp)

foreach(target mesh colmap scene_json image)
  add_executable(fuzz_${target} fuzz_${target}.cc)
  target_link_libraries(fuzz_${target} PRIVATE sunshift_fuzz_io)
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer,${SUNSHIFT_FUZZ_SANITIZERS})
  set_target_properties(fuzz_${target} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
endforeach()
