# ptsil::client: the C++ client library; ptsil-client: the CLI over it; ptsil::render: pictures
# and line files with cairo (no gRPC).
find_package(PkgConfig REQUIRED)
pkg_check_modules(CAIRO REQUIRED IMPORTED_TARGET cairo)
add_library(ptsil_render src/render.cc src/views.cc)
add_library(ptsil::render ALIAS ptsil_render)
target_include_directories(ptsil_render PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ptsil_render PUBLIC ptsil::core PkgConfig::CAIRO PRIVATE ptsil_build_flags)

add_library(ptsil_client src/client.cc src/connection.cc src/failover.cc src/health.cc
  src/load.cc)
add_library(ptsil::client ALIAS ptsil_client)
target_include_directories(ptsil_client PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ptsil_client
  PUBLIC ptsil::core ptsil::proto gRPC::grpc++ ptsil::render
  PRIVATE ptsil_build_flags)

add_executable(ptsil-client cli/ptsil_client.cc cli/options.cc cli/render_command.cc
  cli/lines_command.cc cli/load_command.cc)
target_link_libraries(ptsil-client PRIVATE ptsil_client ptsil_build_flags)
