# The Python module `import ccap` (docs/python.md): the C++ extension ccap._ccap (pybind11) and the pure-Python
# layer python/ccap/, laid out in the build tree as BUILD/python/ccap/ so that PYTHONPATH=BUILD/python imports it.
set(ccap_py_dir ${CMAKE_CURRENT_BINARY_DIR}/ccap)
# NO_EXTRAS: no LTO (a minute of serial link time in CI for a module that only forwards to libccap).
pybind11_add_module(ccap_python MODULE NO_EXTRAS src/ccap_module.cpp)
set_target_properties(ccap_python PROPERTIES OUTPUT_NAME _ccap LIBRARY_OUTPUT_DIRECTORY ${ccap_py_dir})
target_link_libraries(ccap_python PRIVATE ccap ccap_synth ccap_warnings)
target_include_directories(ccap_python PRIVATE ${PROJECT_SOURCE_DIR}/lib/src)  # util/round.hpp: the files' precision
if(TARGET ccap_bench_core)
  # The metrics are the benchmark's own code (bench/metrics.cpp, bench/truth.cpp), not a copy.
  target_link_libraries(ccap_python PRIVATE ccap_bench_core)
  target_compile_definitions(ccap_python PRIVATE CCAP_PYTHON_METRICS)
else()
  message(STATUS "ccap Python module: without the metrics (they need CCAP_BUILD_BENCH)")
endif()

file(GLOB ccap_py_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/ccap/*.py)
set(ccap_py_copies "")
foreach(src ${ccap_py_sources})
  get_filename_component(name ${src} NAME)
  add_custom_command(OUTPUT ${ccap_py_dir}/${name} COMMAND ${CMAKE_COMMAND} -E copy ${src} ${ccap_py_dir}/${name}
                     DEPENDS ${src})
  list(APPEND ccap_py_copies ${ccap_py_dir}/${name})
endforeach()
add_custom_target(ccap_python_files ALL DEPENDS ${ccap_py_copies})
add_dependencies(ccap_python ccap_python_files)

# Installed as PREFIX/lib/pythonX.Y/site-packages/ccap (PYTHONPATH=PREFIX/lib/pythonX.Y/site-packages), next to
# libccap in PREFIX/lib, which the module finds by its RPATH.
set(CCAP_PYTHON_INSTALL_DIR "${CMAKE_INSTALL_LIBDIR}/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/site-packages"
    CACHE STRING "Where (under the prefix, or absolute) the ccap Python package is installed")
if(IS_ABSOLUTE "${CCAP_PYTHON_INSTALL_DIR}")
  set(ccap_py_install_abs "${CCAP_PYTHON_INSTALL_DIR}")
else()
  set(ccap_py_install_abs "${CMAKE_INSTALL_PREFIX}/${CCAP_PYTHON_INSTALL_DIR}")
endif()
file(RELATIVE_PATH ccap_py_to_lib ${ccap_py_install_abs}/ccap ${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_LIBDIR})
set_target_properties(ccap_python PROPERTIES INSTALL_RPATH "$ORIGIN/${ccap_py_to_lib}")
install(TARGETS ccap_python LIBRARY DESTINATION ${CCAP_PYTHON_INSTALL_DIR}/ccap)
install(FILES ${ccap_py_sources} DESTINATION ${CCAP_PYTHON_INSTALL_DIR}/ccap)

if(CCAP_BUILD_TESTS AND NOT CCAP_SANITIZE)
  # Not under the sanitizers: the extension is loaded by an uninstrumented python3, which would need libasan
  # LD_PRELOADed and then reports CPython's own allocations; the C++ under it is covered by the GoogleTest suite.
  add_test(NAME python_pytest
    COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  set_tests_properties(python_pytest PROPERTIES TIMEOUT 300 ENVIRONMENT
    "PYTHONPATH=${CMAKE_CURRENT_BINARY_DIR};CCAP_BUILD_DIR=${PROJECT_BINARY_DIR};CMAKE_COMMAND=${CMAKE_COMMAND};CCAP_PYTHON_INSTALL_DIR=${CCAP_PYTHON_INSTALL_DIR};CCAP_TOOLS_DIR=$<TARGET_FILE_DIR:ccap-label>;CCAP_SOURCE_DIR=${PROJECT_SOURCE_DIR};PYTHONDONTWRITEBYTECODE=1")
endif()
