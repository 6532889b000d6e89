# libFuzzer targets (clang only): cmake -S . -B build-fuzz -DCCAP_FUZZ=ON -DCMAKE_CXX_COMPILER=clang++;
# .ci/fuzz builds and runs them for a bounded time. Only the modules the readers need are built, so
# the fuzz build stays small.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "CCAP_FUZZ needs clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
endif()
set(fuzz_flags -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -g -O1)

set(schema_cpp "${CMAKE_CURRENT_BINARY_DIR}/generated/schemas.cpp")
file(GLOB schema_files CONFIGURE_DEPENDS "${PROJECT_SOURCE_DIR}/data/schema/*.schema.json")
add_custom_command(
  OUTPUT "${schema_cpp}"
  COMMAND ${CMAKE_COMMAND} -DSCHEMA_DIR=${PROJECT_SOURCE_DIR}/data/schema -DOUTPUT=${schema_cpp}
          -P ${PROJECT_SOURCE_DIR}/cmake/embed_schemas.cmake
  DEPENDS ${schema_files} ${PROJECT_SOURCE_DIR}/cmake/embed_schemas.cmake)

set(lib ${PROJECT_SOURCE_DIR}/lib/src)
add_library(ccap_fuzz_core STATIC ${lib}/error.cpp ${lib}/rig.cpp ${lib}/shot.cpp ${lib}/io/json_file.cpp ${lib}/io/rig_file.cpp ${lib}/io/shot_file.cpp ${lib}/io/pins_file.cpp ${lib}/io/centers_file.cpp ${lib}/io/solved_file.cpp ${lib}/io/slice_file.cpp ${schema_cpp})
target_include_directories(ccap_fuzz_core PUBLIC ${PROJECT_SOURCE_DIR}/lib/include PRIVATE ${lib})
target_compile_options(ccap_fuzz_core PRIVATE ${fuzz_flags} -fsanitize=fuzzer-no-link)
target_link_libraries(ccap_fuzz_core PUBLIC ${OpenCV_LIBS} nlohmann_json::nlohmann_json valijson Ceres::ceres)

# The SVG import and the image path (OpenImageIO, which is not instrumented: findings there are
# found through ccap's calls, coverage guides only ccap's own code).
add_library(ccap_fuzz_more STATIC ${lib}/svg.cpp ${lib}/render.cpp ${lib}/sequence.cpp ${lib}/edges.cpp)
target_compile_options(ccap_fuzz_more PRIVATE ${fuzz_flags} -fsanitize=fuzzer-no-link)
target_link_libraries(ccap_fuzz_more PUBLIC ccap_fuzz_core OpenImageIO::OpenImageIO ZLIB::ZLIB)

# .ci/fuzz runs every target listed here.
foreach(target fuzz_json_readers fuzz_svg_readers fuzz_image_headers)
  add_executable(${target} ${target}.cpp)
  target_compile_options(${target} PRIVATE ${fuzz_flags} -fsanitize=fuzzer)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(${target} PRIVATE ccap_fuzz_more)
endforeach()
