set(CCAP_MODULES
  error rig shot files sequence render svg synth
  edges pretrack energy flow solver snap mattes)

set(sources "")
set(headers "")
foreach(m ${CCAP_MODULES})
  list(APPEND sources src/${m}.cpp)
  list(APPEND headers include/opencv2/ccap/${m}.hpp)
endforeach()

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
  set_source_files_properties(src/files.cpp PROPERTIES COMPILE_OPTIONS -Wno-maybe-uninitialized)
endif()
target_include_directories(ccap PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(ccap
  PUBLIC ${OpenCV_LIBS} nlohmann_json::nlohmann_json
  PRIVATE OpenImageIO::OpenImageIO Ceres::ceres $<BUILD_INTERFACE:valijson> $<BUILD_INTERFACE:ccap_warnings>)
target_compile_definitions(ccap PRIVATE CCAP_VERSION="${PROJECT_VERSION}")
set_target_properties(ccap PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})

install(TARGETS ccap EXPORT ccapTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(FILES include/opencv2/ccap.hpp DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/opencv2)
install(FILES ${headers} include/opencv2/ccap/progress.hpp DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/opencv2/ccap)
