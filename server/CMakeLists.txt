# ptsil-server: a thin main over ptsil_server_lib (registry, service, persistence), which the
# service tests and benchmarks also run in process.
add_library(ptsil_server_lib STATIC
  auth.cc
  ingest_decoder.cc
  call_limits.cc
  listen.cc
  memory_budget.cc
  metrics.cc
  registry.cc
  server.cc
  service.cc
  status.cc
  worker_pool.cc)
add_library(ptsil::server ALIAS ptsil_server_lib)
target_include_directories(ptsil_server_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(ptsil_server_lib
  PUBLIC ptsil::core ptsil::proto gRPC::grpc++ spdlog::spdlog
  PRIVATE gRPC::grpc++_reflection prometheus-cpp::pull ptsil_build_flags)

add_executable(ptsil-server main.cc)
target_link_libraries(ptsil-server PRIVATE ptsil_server_lib ptsil_build_flags)
