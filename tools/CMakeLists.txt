add_library(ccap_tool_common STATIC tool_common.cpp)
target_link_libraries(ccap_tool_common PUBLIC ccap CLI11::CLI11 PRIVATE ccap_warnings)
target_compile_definitions(ccap_tool_common PRIVATE CCAP_VERSION="${PROJECT_VERSION}")

foreach(tool ccap-label ccap-pretrack ccap-solve ccap-snap ccap-synth)
  add_executable(${tool} ${tool}.cpp)
  target_link_libraries(${tool} PRIVATE ccap_tool_common ccap_warnings)
  install(TARGETS ${tool} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endforeach()
