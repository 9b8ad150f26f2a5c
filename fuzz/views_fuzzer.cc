// ReadViewsFile on arbitrary bytes: finite cameras, at least one, or ptsil::Error.

#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include "fuzz_util.h"
#include "ptsil/error.h"
#include "ptsil/render.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const ptsil::fuzz::MemoryFile file(data, size);
  try {
    const auto cameras = ptsil::ReadViewsFile(file.path());
    if (cameras.empty()) std::abort();
    for (const auto& c : cameras) {
      if (!c.eye.allFinite() || !(c.fov_deg > 0 && c.fov_deg < 180)) std::abort();
    }
  } catch (const ptsil::Error&) {
  }
  return 0;
}
