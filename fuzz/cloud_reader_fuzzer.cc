// ReadPointCloud on arbitrary bytes, in the format PTSIL_FUZZ_FORMAT names (kPly, kXyz, kOff): it
// returns finite points or throws ptsil::Error, nothing else.

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <sstream>
#include <string>

#include "ptsil/error.h"
#include "ptsil/io.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  try {
    const ptsil::Points points =
        ptsil::ReadPointCloud(in, "fuzz", ptsil::CloudFormat::PTSIL_FUZZ_FORMAT);
    for (const auto& p : points) {
      if (!p.allFinite()) std::abort();
    }
  } catch (const ptsil::Error&) {
  }
  return 0;
}
