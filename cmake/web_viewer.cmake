# The browser viewer (client/web): npm ci when package-lock.json changed, then client/web/build.mjs
# (protoc-gen-es over proto/ptsil/v1/ptsil.proto, esbuild bundle) into ${PTSIL_WEB_DIST}.
# Sets PTSIL_WEB_DIST and PTSIL_WEB_FILES for server/ to embed.
set(web_src ${PROJECT_SOURCE_DIR}/client/web)
find_program(PTSIL_NODE node)
find_program(PTSIL_NPM npm)
if(NOT PTSIL_NODE OR NOT PTSIL_NPM)
  message(FATAL_ERROR
    "The web viewer (client/web) needs Node.js (>= 20) and npm, which were not found on PATH. "
    "Run `bash deploy/install-deps.sh` (Debian: apt-get install nodejs npm), or configure with "
    "-DPTSIL_BUILD_WEB=OFF to build a server without the viewer (GET / then answers 404).")
endif()
set(PTSIL_WEB_DIST ${CMAKE_BINARY_DIR}/web)
set(PTSIL_WEB_FILES index.html viewer.js)
file(GLOB web_sources CONFIGURE_DEPENDS ${web_src}/src/*)
add_custom_command(OUTPUT ${web_src}/node_modules/.package-lock.json
  COMMAND ${PTSIL_NPM} ci --no-audit --no-fund
  WORKING_DIRECTORY ${web_src}
  DEPENDS ${web_src}/package.json ${web_src}/package-lock.json
  COMMENT "npm ci in client/web")
set(web_outputs ${PTSIL_WEB_FILES})
list(TRANSFORM web_outputs PREPEND ${PTSIL_WEB_DIST}/)
add_custom_command(OUTPUT ${web_outputs}
  COMMAND ${PTSIL_NODE} ${web_src}/build.mjs --out ${PTSIL_WEB_DIST}
          --protoc ${Protobuf_PROTOC_EXECUTABLE} --proto-dir ${PROJECT_SOURCE_DIR}/proto
  WORKING_DIRECTORY ${web_src}
  DEPENDS ${web_sources} ${web_src}/build.mjs ${web_src}/node_modules/.package-lock.json
          ${PROJECT_SOURCE_DIR}/proto/ptsil/v1/ptsil.proto
  COMMENT "Building the web viewer (protoc-gen-es, esbuild)")
add_custom_target(ptsil_web_viewer DEPENDS ${web_outputs})
