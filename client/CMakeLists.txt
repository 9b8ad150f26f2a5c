# ptsil::client: the C++ client library; ptsil-client: the CLI over it.
add_library(ptsil_client src/client.cc)
add_library(ptsil::client ALIAS ptsil_client)
target_include_directories(ptsil_client PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ptsil_client
  PUBLIC ptsil::core ptsil::proto gRPC::grpc++
  PRIVATE ptsil_build_flags)

add_executable(ptsil-client cli/ptsil_client.cc)
target_link_libraries(ptsil-client PRIVATE ptsil_client ptsil_build_flags)
