cmake_minimum_required(VERSION 3.16)
project(ccap VERSION 0.1.0 DESCRIPTION "Cartoon capture by key-frame based contour tracking" LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(CCAP_BUILD_TESTS "Build the GoogleTest suite" ON)
option(CCAP_BUILD_BENCH "Build the benchmark runner" ON)
option(CCAP_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(CCAP_WERROR "Treat warnings as errors" OFF)
option(CCAP_FUZZ "Build only the libFuzzer targets of fuzz/ (clang)" OFF)
# Every tool parses the same heavy headers (CLI11 alone is 6 s a file, nlohmann-json, the ccap headers):
# one precompiled header shared by the tools took ccap-solve.cpp from 17.0 to 13.2 s in a clean CI build.
# (The tests' files gained nothing from one: their time is in compiling the test code itself.)
option(CCAP_PCH "Precompile the tools' common headers" ON)
# The Python module (python/, docs/python.md) needs pybind11 and Python's headers; without them it is left out.
# Debian's /usr/bin/python3 is the default interpreter (its numpy and pytest are the ones .ci/setup installs).
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python interpreter for the ccap module and the Python tests")
endif()
if(CMAKE_VERSION VERSION_LESS 3.18)  # FindPython's Development.Module is 3.18's
  find_package(Python3 COMPONENTS Interpreter Development QUIET)
else()
  find_package(Python3 COMPONENTS Interpreter Development.Module QUIET)
endif()
if(Python3_Development.Module_FOUND OR Python3_Development_FOUND)
  find_package(pybind11 2.6 CONFIG QUIET)
endif()
if(pybind11_FOUND AND NOT CCAP_SANITIZE)
  option(CCAP_BUILD_PYTHON "Build the Python module (import ccap)" ON)
elseif(pybind11_FOUND)
  # An uninstrumented python3 cannot load a sanitized module without LD_PRELOAD of libasan: left out by default.
  option(CCAP_BUILD_PYTHON "Build the Python module (import ccap; off by default with CCAP_SANITIZE)" OFF)
else()
  option(CCAP_BUILD_PYTHON "Build the Python module (import ccap; needs pybind11 and Python headers)" OFF)
endif()
if(CCAP_BUILD_PYTHON AND NOT pybind11_FOUND)
  message(FATAL_ERROR "CCAP_BUILD_PYTHON needs pybind11 (Debian: pybind11-dev python3-dev)")
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

find_package(OpenCV 4.5 REQUIRED COMPONENTS core imgproc imgcodecs video)
find_package(OpenImageIO 2.2 REQUIRED)
find_package(Ceres 2.0 REQUIRED)
find_package(nlohmann_json 3.9 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(valijson REQUIRED)
find_package(ZLIB REQUIRED)  # the PNG data check before OpenImageIO decodes (lib/src/sequence.cpp)

add_library(ccap_warnings INTERFACE)
target_compile_options(ccap_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wconversion
                       -Wno-sign-conversion $<$<BOOL:${CCAP_WERROR}>:-Werror>)
if(CCAP_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
  # Eigen switches to its hand-made aligned malloc under ASan, so matrices that the
  # (uninstrumented) Ceres library allocates would be freed with the wrong function.
  # glibc's and ASan's malloc both align to 16 bytes, which is all Eigen needs here.
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
endif()

include(GNUInstallDirs)
if(CCAP_FUZZ)
  add_subdirectory(fuzz)
  return()
endif()
add_subdirectory(lib)
add_subdirectory(tools)
if(CCAP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(CCAP_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(CCAP_BUILD_PYTHON)
  add_subdirectory(python)  # after bench/: the module links the benchmark's metrics when they are built
endif()

# Package config so that find_package(ccap) + ccap::ccap works after cmake --install.
include(CMakePackageConfigHelpers)
install(EXPORT ccapTargets NAMESPACE ccap:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/ccap)
configure_package_config_file(cmake/ccapConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/ccapConfig.cmake
                              INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/ccap)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/ccapConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/ccapConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/ccapConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/ccap)
install(DIRECTORY data/schema DESTINATION ${CMAKE_INSTALL_DATADIR}/ccap)

# Host plug-ins under PREFIX/share/ccap/plugins: the Blender add-on (folder and an installable zip),
# the Nuke module, the Make fragment (which finds the installed tools in PREFIX/bin by itself) and the
# Slurm submitter.
set(ccap_blender_zip ${CMAKE_CURRENT_BINARY_DIR}/ccap_blender.zip)
file(GLOB ccap_blender_files CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/plugins/blender/ccap_blender/*.py)
set(ccap_blender_stage ${CMAKE_CURRENT_BINARY_DIR}/blender-zip)
file(MAKE_DIRECTORY ${ccap_blender_stage})
# Zipped from a copy of the sources only (no __pycache__ from tests that import the add-on).
add_custom_command(OUTPUT ${ccap_blender_zip}
  COMMAND ${CMAKE_COMMAND} -E rm -rf ${ccap_blender_stage}/ccap_blender
  COMMAND ${CMAKE_COMMAND} -E make_directory ${ccap_blender_stage}/ccap_blender
  COMMAND ${CMAKE_COMMAND} -E copy ${ccap_blender_files} ${ccap_blender_stage}/ccap_blender/
  COMMAND ${CMAKE_COMMAND} -E tar cf ${ccap_blender_zip} --format=zip --mtime=2000-01-01 -- ccap_blender
  WORKING_DIRECTORY ${ccap_blender_stage}
  DEPENDS ${ccap_blender_files}
  COMMENT "Zipping the Blender add-on")
add_custom_target(ccap_blender_zip ALL DEPENDS ${ccap_blender_zip})
install(FILES ${ccap_blender_files} DESTINATION ${CMAKE_INSTALL_DATADIR}/ccap/plugins/blender/ccap_blender)
install(FILES ${ccap_blender_zip} DESTINATION ${CMAKE_INSTALL_DATADIR}/ccap/plugins/blender)
install(FILES plugins/nuke/ccap_nuke.py DESTINATION ${CMAKE_INSTALL_DATADIR}/ccap/plugins/nuke)
install(FILES plugins/make/ccap.mk DESTINATION ${CMAKE_INSTALL_DATADIR}/ccap/plugins/make)
install(PROGRAMS plugins/slurm/ccap_slurm.py DESTINATION ${CMAKE_INSTALL_DATADIR}/ccap/plugins/slurm)
install(FILES plugins/README.md DESTINATION ${CMAKE_INSTALL_DATADIR}/ccap/plugins)
