# The quality suite: synthetic shapes with analytic truth, and the real-mesh harness. Every
# *_test.cc here but meshes_test.cc (below) becomes its own gtest executable (quality_<name>),
# labelled `quality`, linked to ptsil::core, the metric helpers shared by the quality tests
# (support.h) and the mesh harness (mesh_quality.h).
add_library(ptsil_quality_support STATIC support.cc)
target_include_directories(ptsil_quality_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(ptsil_quality_support PUBLIC ptsil::core PRIVATE ptsil_build_flags)

# The real-mesh harness (issue 10): mesh truth and the measurements, shared by
# ptsil-bench-meshes and the mesh tests.
add_library(ptsil_mesh_quality STATIC mesh_truth.cc mesh_quality.cc)
target_include_directories(ptsil_mesh_quality PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(ptsil_mesh_quality PUBLIC ptsil_quality_support ptsil::core
                      PRIVATE nanoflann::nanoflann ptsil_build_flags)

file(GLOB ptsil_quality_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
list(FILTER ptsil_quality_tests EXCLUDE REGEX "/meshes_test\\.cc$")
foreach(src ${ptsil_quality_tests})
  get_filename_component(name ${src} NAME_WE)
  set(target quality_${name})
  add_executable(${target} ${src})
  target_link_libraries(${target} PRIVATE ptsil_mesh_quality ptsil_quality_support ptsil::core GTest::gtest
                        GTest::gtest_main ptsil_build_flags)
  # Suites named *Targets hold the thresholds not met yet (umbrella_quality_test.cc,
  # silhouette_quality_test.cc): label `targets`, registered only with -DPTSIL_TARGET_TESTS=ON.
  gtest_discover_tests(${target} TEST_FILTER "-*Targets.*" DISCOVERY_TIMEOUT 60
                       PROPERTIES LABELS quality TIMEOUT 600)
  if(PTSIL_TARGET_TESTS AND name MATCHES "^(umbrella|silhouette)_quality_test$")
    gtest_discover_tests(${target} TEST_FILTER "*Targets.*" DISCOVERY_TIMEOUT 60
                         PROPERTIES LABELS targets TIMEOUT 600)
  endif()
endforeach()

# The issue-10 thresholds on the real meshes (deploy/fetch-meshes.sh): always built, registered
# with ctest (label `meshes`) only with -DPTSIL_MESH_TESTS=ON, until core meets them.
add_executable(quality_meshes_test meshes_test.cc)
target_link_libraries(quality_meshes_test PRIVATE ptsil_mesh_quality GTest::gtest GTest::gtest_main
                      ptsil_build_flags)
target_compile_definitions(quality_meshes_test
                           PRIVATE PTSIL_DEFAULT_MESH_DIR="${PROJECT_SOURCE_DIR}/build/meshes")
if(PTSIL_MESH_TESTS)
  gtest_discover_tests(quality_meshes_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS meshes TIMEOUT 900)
endif()
