#pragma once

#include <array>
#include <cstdint>
#include <istream>
#include <string>
#include <vector>

#include "ptsil/cloud.h"

namespace ptsil {

/// File formats ptsil reads. For meshes (PLY with faces, OFF) the vertices are the cloud.
enum class CloudFormat { kAuto, kPly, kXyz, kOff };

/// Reads the points of a PLY (ascii, binary_little_endian, binary_big_endian; x y z as any PLY
/// scalar type; other properties and elements skipped), XYZ text (3 or more numeric columns per
/// line, '#' comments and blank lines skipped) or OFF (vertices only) file. kAuto picks the format
/// from the magic line ("ply", "OFF"/"COFF"/"NOFF"...) and otherwise from the extension.
/// Throws Error(kNotFound) for a missing file and Error(kInvalidArgument) for anything malformed,
/// truncated, empty, with wrong counts or NaN/Inf coordinates; the message names the file and the
/// line (text) or byte offset (binary) and what was expected there.
Points ReadPointCloud(const std::string& path, CloudFormat format = CloudFormat::kAuto);

/// Same as ReadPointCloud, from a stream; `name` is used in error messages.
Points ReadPointCloud(std::istream& in, const std::string& name, CloudFormat format);

/// One extra per-vertex property for WritePly, stored as the named PLY scalar type.
struct PlyProperty {
  enum class Type { kUChar, kInt, kUInt, kFloat, kDouble };
  std::string name;
  Type type = Type::kFloat;
  std::vector<double> values;  // one per point
};

/// Writes a binary little-endian PLY: vertex x y z (float, or double when `double_coords`), then the
/// extra properties in order, then an optional face element (list uchar int vertex_indices).
/// Throws Error(kInvalidArgument) if a property has the wrong length or a face index is out of
/// range, and Error(kNotFound) if the file cannot be created.
void WritePly(const std::string& path, const Points& points,
              const std::vector<PlyProperty>& properties = {},
              const std::vector<std::array<PointId, 3>>& faces = {}, bool double_coords = false);

}  // namespace ptsil
