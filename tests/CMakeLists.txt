find_package(GTest REQUIRED)
include(GoogleTest)

# One test binary per library header (tests/test_<module>.cpp) plus tool end-to-end tests
# (tests/test_tool_<name>.cpp). Shared fixtures live in tests/support.*.
add_library(ccap_test_support STATIC support.cpp)
target_link_libraries(ccap_test_support PUBLIC ccap ccap_synth GTest::gtest OpenImageIO::OpenImageIO Ceres::ceres)
# Tests of internals include the library's private headers (lib/src/...).
target_include_directories(ccap_test_support PUBLIC ${PROJECT_SOURCE_DIR}/lib/src)
target_compile_definitions(ccap_test_support PUBLIC
  CCAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  CCAP_SHARED_DIR="${PROJECT_SOURCE_DIR}/../shared"
  CCAP_TOOLS_DIR="$<TARGET_FILE_DIR:ccap-label>")

file(GLOB test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
list(SORT test_sources)
if(NOT CCAP_BUILD_BENCH)
  # test_bench checks the benchmark's metrics and links bench/'s code.
  list(FILTER test_sources EXCLUDE REGEX "/test_bench\\.cpp$")
endif()
if(NOT TARGET ccap-edit)
  # The window test needs the editor (built when OpenCV has highgui).
  list(FILTER test_sources EXCLUDE REGEX "/test_tool_edit\\.cpp$")
endif()
foreach(src ${test_sources})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE ccap_test_support GTest::gtest_main ccap_warnings)
  if(name MATCHES "^test_tool" OR name STREQUAL "test_edit")
    add_dependencies(${name} ccap-label ccap-pretrack ccap-solve ccap-snap ccap-synth ccap-merge)
    if(TARGET ccap-edit)
      add_dependencies(${name} ccap-edit)
    endif()
  endif()
  if(name STREQUAL "test_tool_bad_inputs" AND CCAP_SANITIZE AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    # The same false -Wmaybe-uninitialized in libstdc++'s <regex> under ASan as lib/src/io/json_file.cpp.
    set_source_files_properties(${src} PROPERTIES COMPILE_OPTIONS -Wno-maybe-uninitialized)
  endif()
  if(name STREQUAL "test_tool_bad_inputs")
    # One process, so that the synthetic shot the corpus damages is made once (tests/bad/cases.txt).
    add_test(NAME BadInputs.Corpus COMMAND ${name})
    set_tests_properties(BadInputs.Corpus PROPERTIES TIMEOUT 900)
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
  endif()
endforeach()
# The tools' shared code (tools/tool_common.*), for what they set in their own process.
target_link_libraries(test_tool_common PRIVATE ccap_tool_common)
target_include_directories(test_tool_common PRIVATE ${PROJECT_SOURCE_DIR}/tools)

# A tiny consumer project built against the installed package.
add_test(NAME consumer_find_package
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DBINARY_DIR=${PROJECT_BINARY_DIR}
          -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer-work -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run.cmake)
set_tests_properties(consumer_find_package PROPERTIES TIMEOUT 600)

# Host-plugin tests (Blender add-on, Nuke logic), see tests/plugins/CMakeLists.txt.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/plugins/CMakeLists.txt)
  add_subdirectory(plugins)
endif()

# A clean build has no CTestCostData.txt, so `ctest -j2` would start tests in the order they are declared
# and the longest (BadInputs.Corpus, python_pytest, plugins_slurm) near the end, leaving one core idle at
# the tail. Seed it with release-build seconds measured here; ctest refines it after every run.
set(ctest_cost_file ${PROJECT_BINARY_DIR}/Testing/Temporary/CTestCostData.txt)
if(NOT EXISTS ${ctest_cost_file})
  configure_file(ctest_cost_seed.txt ${ctest_cost_file} COPYONLY)
endif()
