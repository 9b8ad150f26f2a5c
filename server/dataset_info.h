#pragma once

// A READY dataset's status as text (the store's NAME.info): what a replica that has not loaded
// the dataset reports for it in ListDatasets. One "key value..." line per field.

#include <optional>
#include <string>

#include "registry.h"

namespace ptsil::server {

std::string EncodeDatasetInfo(const DatasetStatus& status);
/// The status `text` describes (state READY, resident_bytes 0: this replica holds none of it), or
/// nothing if a field is missing or malformed.
std::optional<DatasetStatus> DecodeDatasetInfo(const std::string& text);

}  // namespace ptsil::server
