# The native core: one static library per the pipeline, the CLI, and the Python module.
# Every .cc under the stage folders is part of the library; *_test.cc files are the unit tests.
file(GLOB_RECURSE SUNSHIFT_LIB_SOURCES CONFIGURE_DEPENDS
  src/core/*.cc src/geometry/*.cc src/io/*.cc src/lighting/*.cc src/intrinsic/*.cc
  src/relight/*.cc src/materials/*.cc src/pipeline/*.cc)
list(FILTER SUNSHIFT_LIB_SOURCES EXCLUDE REGEX "_test\\.cc$")

add_library(sunshift_core STATIC ${SUNSHIFT_LIB_SOURCES})
target_include_directories(sunshift_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_compile_definitions(sunshift_core PUBLIC SUNSHIFT_VERSION="${PROJECT_VERSION}")
target_link_libraries(sunshift_core
  PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE embree TBB::tbb PkgConfig::OIIO OpenEXR::OpenEXR assimp::assimp
          Threads::Threads)

add_executable(sunshift src/cli/main.cc)
target_link_libraries(sunshift PRIVATE sunshift_core CLI11::CLI11)
set_target_properties(sunshift PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)

# The module goes inside the add-on package so blender_addon/sunshift/ is self-contained.
pybind11_add_module(_native NO_EXTRAS src/python/module.cc)
target_link_libraries(_native PRIVATE sunshift_core)
set(SUNSHIFT_ADDON_DIR ${PROJECT_SOURCE_DIR}/blender_addon/sunshift)
set_target_properties(_native PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${SUNSHIFT_ADDON_DIR})

if(SUNSHIFT_BUILD_TESTS)
  file(GLOB_RECURSE SUNSHIFT_TEST_SOURCES CONFIGURE_DEPENDS src/*_test.cc)
  list(APPEND SUNSHIFT_TEST_SOURCES fuzz/inputs.cc fuzz/regression_test.cc)  # replays tests/fuzz/
  add_executable(sunshift_tests ${SUNSHIFT_TEST_SOURCES})
  target_link_libraries(sunshift_tests PRIVATE sunshift_core GTest::gtest_main embree TBB::tbb
                        nlohmann_json::nlohmann_json)
  target_compile_definitions(sunshift_tests PRIVATE SUNSHIFT_TEST_DATA="${PROJECT_SOURCE_DIR}/tests/data")
  gtest_discover_tests(sunshift_tests PROPERTIES LABELS cpp DISCOVERY_TIMEOUT 60)
endif()

# Measurement harness of the caster and the new-sun visibility (bench/caster_bench.cc): reports,
# never asserts; built with the tests so CI compiles it.
if(SUNSHIFT_BUILD_TESTS)
  add_executable(caster_bench ${PROJECT_SOURCE_DIR}/bench/caster_bench.cc)
  target_link_libraries(caster_bench PRIVATE sunshift_core)
  set_target_properties(caster_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
  add_executable(caster_sensitivity ${PROJECT_SOURCE_DIR}/bench/caster_sensitivity.cc)
  target_link_libraries(caster_sensitivity PRIVATE sunshift_core)
  set_target_properties(caster_sensitivity PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
endif()
# Measurement harness of the camera-ray (silhouette) free-space evidence (bench/silhouette_bench.cc):
# reports, never asserts; built with the tests so CI compiles it.
if(SUNSHIFT_BUILD_TESTS)
  add_executable(silhouette_bench ${PROJECT_SOURCE_DIR}/bench/silhouette_bench.cc)
  target_link_libraries(silhouette_bench PRIVATE sunshift_core TBB::tbb nlohmann_json::nlohmann_json)
  set_target_properties(silhouette_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
endif()
