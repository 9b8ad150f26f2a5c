# The quality suite: synthetic shapes with analytic truth. Every *_test.cc here becomes its own
# gtest executable (quality_<name>), labelled `quality`, linked to ptsil::core and to the metric
# helpers shared by the quality tests (support.h).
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
  gtest_discover_tests(${target} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS quality TIMEOUT 600)
endforeach()
