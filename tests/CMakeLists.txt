# Python (pytest on /usr/bin/python3) and Blender tests, registered with CTest beside the C++ ones
# so that one `ctest` runs all three kinds.
set(SUNSHIFT_TEST_ENV
  "PYTHONPATH=${PROJECT_SOURCE_DIR}/blender_addon:${CMAKE_CURRENT_SOURCE_DIR}"
  "SUNSHIFT_CLI=${PROJECT_BINARY_DIR}/bin/sunshift"
  "SUNSHIFT_SOURCE_DIR=${PROJECT_SOURCE_DIR}"
  "PYTHONDONTWRITEBYTECODE=1")

add_test(NAME python COMMAND ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider -p no_skip_plugin
         ${CMAKE_CURRENT_SOURCE_DIR}/python)
set_tests_properties(python PROPERTIES LABELS python ENVIRONMENT "${SUNSHIFT_TEST_ENV}")

find_program(BLENDER_EXECUTABLE blender REQUIRED)
add_test(NAME blender COMMAND ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider -p no_skip_plugin
         ${CMAKE_CURRENT_SOURCE_DIR}/blender)
set_tests_properties(blender PROPERTIES LABELS blender
                     ENVIRONMENT "${SUNSHIFT_TEST_ENV};BLENDER=${BLENDER_EXECUTABLE}")
