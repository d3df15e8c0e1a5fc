# Python (pytest on /usr/bin/python3) and Blender tests, registered with CTest beside the C++ ones
# so that one `ctest` runs all three kinds.
set(SUNSHIFT_TEST_ENV
  "PYTHONPATH=${PROJECT_SOURCE_DIR}/blender_addon:${CMAKE_CURRENT_SOURCE_DIR}"
  "SUNSHIFT_CLI=${PROJECT_BINARY_DIR}/bin/sunshift"
  "SUNSHIFT_SOURCE_DIR=${PROJECT_SOURCE_DIR}"
  "PYTHONDONTWRITEBYTECODE=1")

# ASan pass (scripts/test-asan.sh, build-asan/): the tests see an overlay of the source tree whose
# add-on folder holds the sanitized module (CMakeLists.txt builds it there). /usr/bin/python3 and
# Blender are not instrumented, so libasan is preloaded, with libstdc++ (ASan's __cxa_throw
# interceptor must find it at start-up). Python leaks at exit by design: no leak checks here.
# A sanitizer finding exits 99, never 1 (which would read as "bad input").
if(SUNSHIFT_SANITIZE)
  set(overlay ${PROJECT_BINARY_DIR}/overlay)
  file(MAKE_DIRECTORY ${overlay}/blender_addon/sunshift)
  file(GLOB top_entries LIST_DIRECTORIES true RELATIVE ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/*)
  foreach(entry IN LISTS top_entries)
    if(NOT entry MATCHES "^(blender_addon|build.*|\\..*)$")
      file(CREATE_LINK ${PROJECT_SOURCE_DIR}/${entry} ${overlay}/${entry} SYMBOLIC)
    endif()
  endforeach()
  file(GLOB addon_entries CONFIGURE_DEPENDS LIST_DIRECTORIES true RELATIVE ${PROJECT_SOURCE_DIR}/blender_addon/sunshift
       ${PROJECT_SOURCE_DIR}/blender_addon/sunshift/*)
  foreach(entry IN LISTS addon_entries)
    if(NOT entry MATCHES "^(__pycache__|_native\\..*)$")
      file(CREATE_LINK ${PROJECT_SOURCE_DIR}/blender_addon/sunshift/${entry} ${overlay}/blender_addon/sunshift/${entry} SYMBOLIC)
    endif()
  endforeach()
  execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=libasan.so
                  OUTPUT_VARIABLE asan_runtime OUTPUT_STRIP_TRAILING_WHITESPACE)
  execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=libstdc++.so
                  OUTPUT_VARIABLE stdcxx_runtime OUTPUT_STRIP_TRAILING_WHITESPACE)
  set(SUNSHIFT_TEST_ENV
    "PYTHONPATH=${overlay}/blender_addon:${CMAKE_CURRENT_SOURCE_DIR}"
    "SUNSHIFT_CLI=${PROJECT_BINARY_DIR}/bin/sunshift"
    "SUNSHIFT_SOURCE_DIR=${overlay}"
    "PYTHONDONTWRITEBYTECODE=1"
    "LD_PRELOAD=${asan_runtime} ${stdcxx_runtime}"
    "ASAN_OPTIONS=detect_leaks=0:exitcode=99:strict_string_checks=1:detect_stack_use_after_return=1"
    "UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1:exitcode=99")
endif()

add_test(NAME python COMMAND ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider -p no_skip_plugin
         ${CMAKE_CURRENT_SOURCE_DIR}/python)
set_tests_properties(python PROPERTIES LABELS python ENVIRONMENT "${SUNSHIFT_TEST_ENV}")

find_program(BLENDER_EXECUTABLE blender REQUIRED)
add_test(NAME blender COMMAND ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider -p no_skip_plugin
         ${CMAKE_CURRENT_SOURCE_DIR}/blender)
set_tests_properties(blender PROPERTIES LABELS blender
                     ENVIRONMENT "${SUNSHIFT_TEST_ENV};BLENDER=${BLENDER_EXECUTABLE}")
