# ptsil-server: a thin main over ptsil_server_lib (registry, service, persistence, web endpoint),
# which the service tests and benchmarks also run in process.
find_package(Boost 1.74 REQUIRED)  # Beast and Asio (header-only), for the web endpoint
find_package(ZLIB REQUIRED)        # gzip for GET /v1/datasets/NAME/points

# The viewer's files compiled in (an empty table without PTSIL_BUILD_WEB; see client/web).
set(PTSIL_WEB_ASSETS_CC ${CMAKE_CURRENT_BINARY_DIR}/web_assets.cc)
if(PTSIL_BUILD_WEB)
  set(web_files ${PTSIL_WEB_FILES})
  list(TRANSFORM web_files PREPEND ${PTSIL_WEB_DIST}/ OUTPUT_VARIABLE web_paths)
  string(REPLACE ";" "," web_list "${PTSIL_WEB_FILES}")
  add_custom_command(OUTPUT ${PTSIL_WEB_ASSETS_CC}
    COMMAND ${CMAKE_COMMAND} -DOUT=${PTSIL_WEB_ASSETS_CC} -DDIR=${PTSIL_WEB_DIST}
            -DFILES=${web_list} -P ${PROJECT_SOURCE_DIR}/cmake/embed_web_assets.cmake
    DEPENDS ${web_paths} ${PROJECT_SOURCE_DIR}/cmake/embed_web_assets.cmake
    COMMENT "Embedding the web viewer" VERBATIM)
else()
  add_custom_command(OUTPUT ${PTSIL_WEB_ASSETS_CC}
    COMMAND ${CMAKE_COMMAND} -DOUT=${PTSIL_WEB_ASSETS_CC} -P
            ${PROJECT_SOURCE_DIR}/cmake/embed_web_assets.cmake
    DEPENDS ${PROJECT_SOURCE_DIR}/cmake/embed_web_assets.cmake VERBATIM)
endif()

add_library(ptsil_server_lib STATIC
  auth.cc
  ingest_decoder.cc
  call_limits.cc
  connection_cap.cc
  dataset_info.cc
  listen.cc
  memory_budget.cc
  metrics.cc
  registry.cc
  server.cc
  service.cc
  status.cc
  store.cc
  view_session.cc
  web_endpoint.cc
  worker_pool.cc
  ${PTSIL_WEB_ASSETS_CC})
add_library(ptsil::server ALIAS ptsil_server_lib)
target_include_directories(ptsil_server_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(ptsil_server_lib
  PUBLIC ptsil::core ptsil::proto gRPC::grpc++ spdlog::spdlog
  PRIVATE gRPC::grpc++_reflection prometheus-cpp::pull Boost::headers ZLIB::ZLIB ptsil_build_flags)

add_executable(ptsil-server main.cc)
target_link_libraries(ptsil-server PRIVATE ptsil_server_lib ptsil_build_flags)
