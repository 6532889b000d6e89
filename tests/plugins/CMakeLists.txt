# Host-plugin tests (plugins/blender, plugins/nuke). A fixture makes a tiny shot with the built tools
# (ccap-synth -> label -> pretrack -> solve -> snap); the Blender test imports its SNAPPED/SOLVED
# files headless and runs the re-solve loop, the Nuke test checks the pure-Python conversion layer.
set(CCAP_PLUGIN_SHOT ${CMAKE_CURRENT_BINARY_DIR}/tiny-shot)

add_test(NAME plugins_tiny_shot
  COMMAND ${CMAKE_COMMAND} -DTOOLS=$<TARGET_FILE_DIR:ccap-label> -DOUT=${CCAP_PLUGIN_SHOT}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/make_tiny_shot.cmake)
set_tests_properties(plugins_tiny_shot PROPERTIES FIXTURES_SETUP ccap_plugin_shot TIMEOUT 300)

find_program(BLENDER blender)
if(BLENDER)
  message(STATUS "Blender add-on test: ${BLENDER}")
  add_test(NAME plugins_blender_import
    COMMAND ${BLENDER} --background --factory-startup --python-exit-code 1
            --python ${CMAKE_CURRENT_SOURCE_DIR}/test_blender_import.py --
            ${CCAP_PLUGIN_SHOT}/snapped.json ${CCAP_PLUGIN_SHOT}/solved.json
            --out ${CMAKE_CURRENT_BINARY_DIR}/blender-out --tools $<TARGET_FILE_DIR:ccap-label>)
  set_tests_properties(plugins_blender_import PROPERTIES FIXTURES_REQUIRED ccap_plugin_shot TIMEOUT 300
    FAIL_REGULAR_EXPRESSION "FAIL ")
else()
  message(STATUS "Blender not found: the Blender add-on test (plugins_blender_import) is skipped")
endif()

find_package(Python3 COMPONENTS Interpreter)
if(Python3_Interpreter_FOUND)
  add_test(NAME plugins_nuke_logic
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/test_nuke_logic.py
            ${CCAP_PLUGIN_SHOT}/snapped.json $<TARGET_FILE_DIR:ccap-label>)
  set_tests_properties(plugins_nuke_logic PROPERTIES FIXTURES_REQUIRED ccap_plugin_shot TIMEOUT 120)
  # The add-on's bpy-free part (files, mapping, PINS), so it is checked where Blender is missing too.
  add_test(NAME plugins_blender_logic COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/test_blender_logic.py)
  set_tests_properties(plugins_blender_logic PROPERTIES TIMEOUT 60)
  # plugins/make/ccap.mk: which stages each change of an input re-runs (its own tiny shot).
  find_program(MAKE_PROGRAM NAMES make gmake)
  if(MAKE_PROGRAM)
    add_test(NAME plugins_make
      COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/test_make.py $<TARGET_FILE_DIR:ccap-label>
              ${CMAKE_CURRENT_BINARY_DIR}/make-work)
    set_tests_properties(plugins_make PROPERTIES TIMEOUT 600)
  endif()
  # plugins/slurm/ccap_slurm.py on a single-node Slurm cluster the test starts (munged, slurmctld, slurmd
  # as root in a temporary folder) and stops. Exit 77 (skipped) without slurm-wlm and munge, a failure
  # when CI is set.
  add_test(NAME plugins_slurm
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/test_slurm.py $<TARGET_FILE_DIR:ccap-label>)
  set_tests_properties(plugins_slurm PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77)
  # Its decisions without Slurm (dry runs and a stand-in sbatch): stages, array indices, options, dependencies.
  add_test(NAME plugins_slurm_plan
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/test_slurm_plan.py ${CMAKE_CURRENT_BINARY_DIR}/slurm-plan-work)
  set_tests_properties(plugins_slurm_plan PROPERTIES TIMEOUT 60)
else()
  message(STATUS "python3 not found: the plug-in logic tests (plugins_nuke_logic, plugins_blender_logic) are skipped")
endif()
