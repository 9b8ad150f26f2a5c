# Service tests (label `service`): a real gRPC server in process on 127.0.0.1 with a free port;
# the CLI tests run the real ptsil-client binary against it.
find_package(Boost 1.74 REQUIRED)  # the web endpoint tests' HTTP and WebSocket clients (Beast)
find_package(ZLIB REQUIRED)
# A slow disk for the honest-errors test: preloaded into the server, it delays the fsync of
# snapshot writes (support/slow_fsync.cc).
add_library(ptsil_test_slow_fsync SHARED support/slow_fsync.cc)
target_link_libraries(ptsil_test_slow_fsync PRIVATE ${CMAKE_DL_LIBS})
target_compile_options(ptsil_test_slow_fsync PRIVATE -Wall -Wextra)
file(GLOB PTSIL_SERVICE_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
foreach(src ${PTSIL_SERVICE_TESTS})
  get_filename_component(name ${src} NAME_WE)
  set(target service_${name})
  add_executable(${target} ${src})
  target_link_libraries(${target} PRIVATE ptsil::server ptsil::client
    GTest::gtest GTest::gtest_main ptsil_build_flags)
  target_compile_definitions(${target} PRIVATE
    PTSIL_CLIENT_BINARY="$<TARGET_FILE:ptsil-client>"
    PTSIL_SERVER_BINARY="$<TARGET_FILE:ptsil-server>"
    PTSIL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  if(name STREQUAL "honest_errors_test")
    target_compile_definitions(${target} PRIVATE
      PTSIL_SLOW_FSYNC_LIBRARY="$<TARGET_FILE:ptsil_test_slow_fsync>")
    add_dependencies(${target} ptsil_test_slow_fsync)
  endif()
  if(name STREQUAL "web_endpoint_test")
    target_link_libraries(${target} PRIVATE Boost::headers ZLIB::ZLIB)
  endif()
  add_dependencies(${target} ptsil-client ptsil-server)
  # The slow-consumer test reads the server's RSS, so it runs alone. The single 1.2-1.6 MB step
  # once blamed on other tests' load came back with it alone; its likely cause, huge-page
  # collapses, is switched off for that server (Spawn, process_util.h).
  set(serial)
  if(name STREQUAL "slow_consumer_test")
    set(serial RUN_SERIAL TRUE)
  endif()
  gtest_discover_tests(${target} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS service TIMEOUT 300 ${serial})
endforeach()
