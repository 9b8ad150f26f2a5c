# ptsil::proto: the wire (messages + gRPC stubs), generated once and linked by server, client and
# tests (with StatusCodeName, ptsil/status_code_name.h). Generated headers are included as "ptsil/v1/ptsil.pb.h" / "ptsil/v1/ptsil.grpc.pb.h".
add_library(ptsil_proto STATIC ptsil/v1/ptsil.proto ptsil/status_code_name.cc)
add_library(ptsil::proto ALIAS ptsil_proto)
target_link_libraries(ptsil_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(ptsil_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR} ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_features(ptsil_proto PUBLIC cxx_std_17)
set_target_properties(ptsil_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)

protobuf_generate(TARGET ptsil_proto LANGUAGE cpp
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET ptsil_proto LANGUAGE grpc
  GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
  PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
