# Benchmarks: every bench/<name>_bench.cc is its own program ptsil-bench-<name>, a plain program
# printing tables (not a test). Service benchmarks (service*_bench.cc) also link the service
# libraries and are built only with the service (PTSIL_BUILD_SERVICE).
file(GLOB PTSIL_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cc)

foreach(src ${PTSIL_BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  string(REGEX REPLACE "_bench$" "" name ${name})
  string(REPLACE "_" "-" name ${name})
  if(name MATCHES "^service" AND NOT TARGET ptsil::client)
    continue()
  endif()
  if(name STREQUAL "meshes" AND NOT TARGET ptsil_mesh_quality)
    continue()  # the harness library is built with the tests (PTSIL_BUILD_TESTS)
  endif()
  set(target ptsil-bench-${name})
  add_executable(${target} ${src})
  target_link_libraries(${target} PRIVATE ptsil::core ptsil_build_flags)
  if(name MATCHES "^service")
    target_link_libraries(${target} PRIVATE ptsil::proto ptsil::client ptsil::server)
  endif()
  if(name STREQUAL "service-web-load")
    find_package(Boost 1.74 REQUIRED)  # Beast's WebSocket client
    target_link_libraries(${target} PRIVATE Boost::headers)
  endif()
endforeach()

if(TARGET ptsil-bench-meshes)
  # The real-mesh harness (tests/quality/mesh_quality.h); meshes from deploy/fetch-meshes.sh.
  target_link_libraries(ptsil-bench-meshes PRIVATE ptsil_mesh_quality)
  target_compile_definitions(ptsil-bench-meshes
                             PRIVATE PTSIL_DEFAULT_MESH_DIR="${PROJECT_SOURCE_DIR}/build/meshes")
endif()

if(TARGET ptsil-bench-preprocess)
  # The bench also times plain nanoflann in input order, the baseline ComputeKnn improves on.
  target_link_libraries(ptsil-bench-preprocess PRIVATE nanoflann::nanoflann)
endif()
