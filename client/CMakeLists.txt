# client/: frame sources (rigs, datasets, simulation), the client pipeline and paintbrush-client.
# Sources in client/ and its subfolders (sim/, stereo/, vo/, laser/, ...).
file(GLOB CLIENT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/*/*.cc)
list(FILTER CLIENT_SOURCES EXCLUDE REGEX ".*_main\\.cc$")
add_library(paintbrush_client STATIC ${CLIENT_SOURCES})
target_link_libraries(paintbrush_client PUBLIC paintbrush::common
  PRIVATE paintbrush_warnings paintbrush_optimise)
add_library(paintbrush::client ALIAS paintbrush_client)

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/client_main.cc)
  add_executable(paintbrush-client client_main.cc)
  target_link_libraries(paintbrush-client PRIVATE paintbrush::client paintbrush_warnings)
endif()
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/sim_main.cc)
  add_executable(paintbrush-sim sim_main.cc)
  target_link_libraries(paintbrush-sim PRIVATE paintbrush::client paintbrush_warnings)
endif()
