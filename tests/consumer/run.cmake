# Installs the built project into a scratch prefix, then configures, builds and runs the consumer.
file(REMOVE_RECURSE "${WORK_DIR}")
execute_process(COMMAND ${CMAKE_COMMAND} --install "${BINARY_DIR}" --prefix "${WORK_DIR}/prefix"
                RESULT_VARIABLE rc OUTPUT_QUIET)
if(rc)
  message(FATAL_ERROR "cmake --install failed: ${rc}")
endif()
execute_process(COMMAND ${CMAKE_COMMAND} -S "${SOURCE_DIR}/tests/consumer" -B "${WORK_DIR}/build"
                        -DCMAKE_PREFIX_PATH=${WORK_DIR}/prefix -DCMAKE_BUILD_TYPE=Release
                RESULT_VARIABLE rc)
if(rc)
  message(FATAL_ERROR "consumer configure failed: ${rc}")
endif()
execute_process(COMMAND ${CMAKE_COMMAND} --build "${WORK_DIR}/build" RESULT_VARIABLE rc)
if(rc)
  message(FATAL_ERROR "consumer build failed: ${rc}")
endif()
execute_process(COMMAND "${WORK_DIR}/build/consumer" RESULT_VARIABLE rc OUTPUT_VARIABLE out)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "consumer run failed (${rc}): ${out}")
endif()
message(STATUS "consumer printed ${out}")

# The installed tools run from the prefix alone (their RUNPATH finds libccap in PREFIX/lib), with
# no help from the environment.
set(prefix "${WORK_DIR}/prefix")
set(ENV{LD_LIBRARY_PATH} "")
foreach(tool ccap-label ccap-pretrack ccap-solve ccap-snap ccap-synth ccap-merge)
  execute_process(COMMAND "${prefix}/bin/${tool}" --version RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "installed ${tool} --version failed (${rc}): ${out}${err}")
  endif()
endforeach()
# The Slurm submitter is installed runnable (its own tests run it from the source tree).
execute_process(COMMAND "${prefix}/share/ccap/plugins/slurm/ccap_slurm.py" --help RESULT_VARIABLE rc OUTPUT_VARIABLE out
                ERROR_VARIABLE err)
if(NOT rc EQUAL 0 OR NOT out MATCHES "--resume")
  message(FATAL_ERROR "installed ccap_slurm.py --help failed (${rc}): ${out}${err}")
endif()
set(shot "${WORK_DIR}/tiny")
foreach(cmd "ccap-synth;-q;-o;${shot};--width;96;--height;64;--frames;3;--detail;0;--seed;2"
            "ccap-label;-q;${shot}/rig.json;-o;${shot}/shot.json")
  list(POP_FRONT cmd tool)
  execute_process(COMMAND "${prefix}/bin/${tool}" ${cmd} RESULT_VARIABLE rc ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "installed ${tool} failed (${rc}): ${err}")
  endif()
endforeach()
if(NOT EXISTS "${shot}/shot.json")
  message(FATAL_ERROR "installed ccap-label wrote no ${shot}/shot.json")
endif()
foreach(f blender/ccap_blender/__init__.py blender/ccap_blender/ccapfile.py blender/ccap_blender/scene.py
          blender/ccap_blender.zip nuke/ccap_nuke.py make/ccap.mk README.md)
  if(NOT EXISTS "${prefix}/share/ccap/plugins/${f}")
    message(FATAL_ERROR "not installed: share/ccap/plugins/${f}")
  endif()
endforeach()
# The zip is what Blender's "Install add-on" takes: one folder ccap_blender/ with the sources.
file(ARCHIVE_EXTRACT INPUT "${prefix}/share/ccap/plugins/blender/ccap_blender.zip" DESTINATION "${WORK_DIR}/unzipped")
file(GLOB_RECURSE unzipped RELATIVE "${WORK_DIR}/unzipped" "${WORK_DIR}/unzipped/*")
list(SORT unzipped)
if(NOT unzipped STREQUAL "ccap_blender/__init__.py;ccap_blender/ccapfile.py;ccap_blender/scene.py")
  message(FATAL_ERROR "ccap_blender.zip holds ${unzipped}")
endif()
# The installed Make fragment finds the installed tools by itself (no BIN=).
find_program(MAKE_PROGRAM NAMES make gmake)
if(MAKE_PROGRAM)
  execute_process(COMMAND ${MAKE_PROGRAM} -s -f "${prefix}/share/ccap/plugins/make/ccap.mk" RIG=${shot}/rig.json
                          OUT=${WORK_DIR}/make-out FLAGS=-q label
                  WORKING_DIRECTORY "${WORK_DIR}" RESULT_VARIABLE rc ERROR_VARIABLE err)
  if(NOT rc EQUAL 0 OR NOT EXISTS "${WORK_DIR}/make-out/shot.json")
    message(FATAL_ERROR "installed ccap.mk label failed (${rc}): ${err}")
  endif()
endif()
message(STATUS "installed tools and plug-ins work from ${prefix}")
