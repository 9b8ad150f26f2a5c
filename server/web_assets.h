#pragma once

// The viewer's static files (client/web built by esbuild), compiled into the server by
// cmake/embed_web_assets.cmake. Empty when the viewer is not built (-DPTSIL_BUILD_WEB=OFF).

#include <cstddef>
#include <string_view>

namespace ptsil::server {

struct WebAsset {
  const char* path;          // URL path, "/index.html", "/viewer.js", ...
  const char* content_type;  // "text/html; charset=utf-8", ...
  const unsigned char* data;
  std::size_t size;
};

/// The asset served at `path` ("/" is "/index.html"), or null.
const WebAsset* FindWebAsset(std::string_view path);

}  // namespace ptsil::server
