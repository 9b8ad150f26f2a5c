# Browser tests (label `browser`): the viewer in Debian's headless Chromium, driven by
# client/web/test/browser_test.mjs (playwright-core) against a real server on 127.0.0.1.
add_executable(browser_viewer_browser_test viewer_browser_test.cc)
target_link_libraries(browser_viewer_browser_test PRIVATE ptsil::server ptsil::client
  GTest::gtest GTest::gtest_main ptsil_build_flags)
target_compile_definitions(browser_viewer_browser_test PRIVATE
  PTSIL_CLIENT_BINARY="$<TARGET_FILE:ptsil-client>"
  PTSIL_SERVER_BINARY="$<TARGET_FILE:ptsil-server>"
  PTSIL_NODE="${PTSIL_NODE}"
  PTSIL_CHROMIUM="/usr/bin/chromium"
  PTSIL_WEB_DIR="${PROJECT_SOURCE_DIR}/client/web")
add_dependencies(browser_viewer_browser_test ptsil-client)
gtest_discover_tests(browser_viewer_browser_test DISCOVERY_TIMEOUT 60
  PROPERTIES LABELS browser TIMEOUT 300)
