# One public header per concept (include/opencv2/ccap/<module>.hpp); the sources by pipeline stage
# (docs/design.md, "Layout"): io/ one file per file format, pretrack/ the centre search, solver/ the
# space-time solve, the rest one per module.
set(CCAP_MODULES
  error rig shot files sequence render svg
  edges pretrack energy flow solver solve_session snap mattes merge edit)
set(headers "")
foreach(m ${CCAP_MODULES})
  list(APPEND headers include/opencv2/ccap/${m}.hpp)
endforeach()
set(sources
  src/error.cpp src/rig.cpp src/shot.cpp src/sequence.cpp src/render.cpp src/svg.cpp
  src/io/json_file.cpp src/io/rig_file.cpp src/io/shot_file.cpp src/io/pins_file.cpp
  src/io/centers_file.cpp src/io/solved_file.cpp src/io/snapped_file.cpp src/io/slice_file.cpp
  src/edges.cpp
  src/pretrack/algorithm1.cpp src/pretrack/key_depth.cpp src/pretrack/matching.cpp src/pretrack/params.cpp
  src/pretrack/rig_order.cpp src/pretrack/poses.cpp src/pretrack/track.cpp src/pretrack/reconcile.cpp
  src/pretrack/paper_search.cpp src/pretrack/pretrack_shot.cpp
  src/energy.cpp src/flow.cpp
  src/solver/problem.cpp src/solver/flow_tracks.cpp src/solver/evidence.cpp src/solver/improved.cpp src/solver/solve_shot.cpp
  src/solver/solve_session.cpp src/solver/solve_options.cpp
  src/snap.cpp src/snap_outputs.cpp src/mattes.cpp src/merge.cpp
  src/edit/document.cpp src/edit/view.cpp src/edit/controller.cpp src/edit/services.cpp)

file(GLOB schema_files CONFIGURE_DEPENDS "${PROJECT_SOURCE_DIR}/data/schema/*.schema.json")
set(schema_cpp "${CMAKE_CURRENT_BINARY_DIR}/generated/schemas.cpp")
add_custom_command(
  OUTPUT "${schema_cpp}"
  COMMAND ${CMAKE_COMMAND} -DSCHEMA_DIR=${PROJECT_SOURCE_DIR}/data/schema -DOUTPUT=${schema_cpp}
          -P ${PROJECT_SOURCE_DIR}/cmake/embed_schemas.cmake
  DEPENDS ${schema_files} ${PROJECT_SOURCE_DIR}/cmake/embed_schemas.cmake
  COMMENT "Embedding JSON Schemas")

add_library(ccap SHARED ${sources} ${schema_cpp})
add_library(ccap::ccap ALIAS ccap)
# GCC 12 reports false -Wmaybe-uninitialized inside libstdc++'s <regex> (used by valijson) when
# instrumented with ASan; silence it for that one file rather than for the whole tree.
if(CCAP_SANITIZE AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set_source_files_properties(src/io/json_file.cpp PROPERTIES COMPILE_OPTIONS -Wno-maybe-uninitialized)
endif()
target_include_directories(ccap PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
# Private headers (lib/src/*/..._internal.hpp): the library's own, and the tests' (tests/CMakeLists.txt).
target_include_directories(ccap PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(ccap
  PUBLIC ${OpenCV_LIBS} nlohmann_json::nlohmann_json
  PRIVATE OpenImageIO::OpenImageIO Ceres::ceres ZLIB::ZLIB $<BUILD_INTERFACE:valijson> $<BUILD_INTERFACE:ccap_warnings>)
target_compile_definitions(ccap PRIVATE CCAP_VERSION="${PROJECT_VERSION}")
set_target_properties(ccap PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})

# The shot generator (ccap-synth, the tests and the benchmark) is its own library, not part of libccap.
add_library(ccap_synth SHARED src/synth.cpp)
add_library(ccap::ccap_synth ALIAS ccap_synth)
target_include_directories(ccap_synth PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(ccap_synth PUBLIC ccap PRIVATE $<BUILD_INTERFACE:ccap_warnings>)
set_target_properties(ccap_synth PROPERTIES INSTALL_RPATH "$ORIGIN" VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})

install(TARGETS ccap ccap_synth EXPORT ccapTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(FILES include/opencv2/ccap.hpp DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/opencv2)
install(FILES ${headers} include/opencv2/ccap/progress.hpp include/opencv2/ccap/synth.hpp DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/opencv2/ccap)
