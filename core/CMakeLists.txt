# ptsil::core: the geometry. Depends publicly on Eigen only; nanoflann stays private.
file(GLOB PTSIL_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_library(ptsil_core STATIC ${PTSIL_CORE_SOURCES})
add_library(ptsil::core ALIAS ptsil_core)
target_include_directories(ptsil_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ptsil_core
  PUBLIC Eigen3::Eigen Threads::Threads
  PRIVATE nanoflann::nanoflann ptsil_build_flags)
target_compile_features(ptsil_core PUBLIC cxx_std_17)
