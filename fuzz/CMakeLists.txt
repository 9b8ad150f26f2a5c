# libFuzzer targets (PTSIL_FUZZ=ON, clang only), built with ASan and UBSan: the PLY, XYZ and OFF
# readers, the views-file parser, snapshot loading and the Ingest stream's decoding. Seed corpora
# in corpus/<target>/; deploy/fuzz.sh builds and runs them all (60 s each by default).
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "PTSIL_FUZZ needs clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
endif()

add_custom_target(ptsil_fuzzers)

function(ptsil_add_fuzzer name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS;DEFINES;INCLUDES" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${ARG_INCLUDES})
  target_compile_definitions(${name} PRIVATE ${ARG_DEFINES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} ptsil_build_flags)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  add_dependencies(ptsil_fuzzers ${name})
endfunction()

foreach(format ply xyz off)
  string(SUBSTRING ${format} 0 1 first)
  string(TOUPPER ${first} first)
  string(SUBSTRING ${format} 1 -1 rest)
  ptsil_add_fuzzer(fuzz_${format} SOURCES cloud_reader_fuzzer.cc LIBS ptsil::core
    DEFINES PTSIL_FUZZ_FORMAT=k${first}${rest})
endforeach()
ptsil_add_fuzzer(fuzz_views SOURCES views_fuzzer.cc ${PROJECT_SOURCE_DIR}/client/src/views.cc
  INCLUDES ${PROJECT_SOURCE_DIR}/client/include LIBS ptsil::core)
ptsil_add_fuzzer(fuzz_snapshot SOURCES snapshot_fuzzer.cc LIBS ptsil::core)
ptsil_add_fuzzer(fuzz_ingest SOURCES ingest_fuzzer.cc ${PROJECT_SOURCE_DIR}/server/ingest_decoder.cc
  INCLUDES ${PROJECT_SOURCE_DIR}/server LIBS ptsil::core ptsil::proto)
