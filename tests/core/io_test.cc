#include "ptsil/io.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <unistd.h>

#include "ptsil/error.h"

namespace ptsil {
namespace {

namespace fs = std::filesystem;

// Every test writes its own files into a fresh directory, removed afterwards.
class IoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    static int counter = 0;
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() / ("ptsil_io_test_" + std::to_string(::getpid()) + "_" +
                                        std::to_string(counter++) + "_" + info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  std::string Path(const std::string& file) const { return (dir_ / file).string(); }

  std::string Write(const std::string& file, const std::string& bytes) const {
    const std::string path = Path(file);
    std::ofstream out(path, std::ios::binary);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    EXPECT_TRUE(out.good());
    return path;
  }

  static std::string Slurp(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
  }

  fs::path dir_;
};

// Appends a value's bytes in the given byte order, independent of the code under test.
template <typename T>
void Put(std::string* out, T v, bool big_endian) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &v, sizeof(T));
  const std::uint16_t probe = 1;
  const bool host_little = *reinterpret_cast<const std::uint8_t*>(&probe) == 1;
  if (big_endian == host_little) std::reverse(bytes, bytes + sizeof(T));
  out->append(bytes, sizeof(T));
}

Points RandomPoints(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-100.0, 100.0);
  Points points(n);
  for (auto& p : points) p = Eigen::Vector3d(u(rng), u(rng), u(rng));
  return points;
}

// Expects `f` to throw Error with `code` and a message containing each of `parts`.
template <typename F>
void ExpectError(F f, ErrorCode code, const std::vector<std::string>& parts) {
  try {
    f();
    ADD_FAILURE() << "no error thrown; expected one mentioning " << parts.front();
  } catch (const Error& e) {
    EXPECT_EQ(static_cast<int>(e.code()), static_cast<int>(code)) << e.what();
    for (const auto& part : parts) {
      EXPECT_NE(std::string(e.what()).find(part), std::string::npos)
          << "message \"" << e.what() << "\" lacks \"" << part << "\"";
    }
  }
}

void ExpectReadError(const std::string& path, const std::vector<std::string>& parts,
                     ErrorCode code = ErrorCode::kInvalidArgument) {
  std::vector<std::string> all = {fs::path(path).filename().string()};
  all.insert(all.end(), parts.begin(), parts.end());
  ExpectError([&] { ReadPointCloud(path); }, code, all);
}

// ---------------------------------------------------------------------------------------------
// WritePly and round trips

TEST_F(IoTest, RoundTripFloatStoresFloatPrecision) {
  const Points points = RandomPoints(1000, 1);
  const std::string path = Path("float.ply");
  WritePly(path, points);
  const Points read = ReadPointCloud(path);
  ASSERT_EQ(read.size(), points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    for (int a = 0; a < 3; ++a) {
      ASSERT_EQ(read[i][a], static_cast<double>(static_cast<float>(points[i][a]))) << i;
    }
  }
  EXPECT_EQ(fs::file_size(path), Slurp(path).find("end_header\n") + 11 + 1000 * 12);
}

TEST_F(IoTest, RoundTripDoubleIsExact) {
  const Points points = RandomPoints(1000, 2);
  const std::string path = Path("double.ply");
  WritePly(path, points, {}, {}, /*double_coords=*/true);
  EXPECT_EQ(ReadPointCloud(path), points);
}

TEST_F(IoTest, RoundTripAcrossBufferBoundaries) {
  // 300k points with a property: several MiB, so every read buffer boundary is crossed.
  const Points points = RandomPoints(300000, 3);
  PlyProperty label{"label", PlyProperty::Type::kUChar, {}};
  for (std::size_t i = 0; i < points.size(); ++i)
    label.values.push_back(static_cast<double>(i % 7));
  const std::string path = Path("big.ply");
  WritePly(path, points, {label}, {}, true);
  EXPECT_EQ(ReadPointCloud(path), points);
}

TEST_F(IoTest, RoundTripAsciiIsExact) {
  const Points points = RandomPoints(500, 4);
  const std::string path = Path("ascii.ply");
  PlyWriteOptions options;
  options.ascii = true;
  options.double_coords = true;
  WritePly(path, points, {{"w", PlyProperty::Type::kFloat, std::vector<double>(500, 0.25)}},
           {{0, 1, 2}}, options);
  EXPECT_EQ(Slurp(path).rfind("ply\nformat ascii 1.0\n", 0), 0u);
  EXPECT_EQ(ReadPointCloud(path), points);
}

TEST_F(IoTest, WritePlyProducesTheStandardLayout) {
  const Points points = {{1, 2, 3}, {-4, 5.5, 6}, {7, 8, -9}};
  const std::vector<PlyProperty> props = {{"boundary", PlyProperty::Type::kUChar, {0, 1, 255}},
                                          {"feature", PlyProperty::Type::kFloat, {0.5, 0.25, 1}},
                                          {"label", PlyProperty::Type::kInt, {-7, 0, 2147483647}},
                                          {"count", PlyProperty::Type::kUInt, {4294967295.0, 1, 2}},
                                          {"weight", PlyProperty::Type::kDouble, {0.1, 0.2, 0.3}}};
  const std::string path = Path("layout.ply");
  WritePly(path, points, props, {{0, 1, 2}, {2, 1, 0}});

  const std::string header =
      "ply\nformat binary_little_endian 1.0\ncomment ptsil\nelement vertex 3\n"
      "property float x\nproperty float y\nproperty float z\nproperty uchar boundary\n"
      "property float feature\nproperty int label\nproperty uint count\n"
      "property double weight\nelement face 2\nproperty list uchar int vertex_indices\n"
      "end_header\n";
  std::string expected = header;
  for (std::size_t i = 0; i < 3; ++i) {
    for (int a = 0; a < 3; ++a) Put(&expected, static_cast<float>(points[i][a]), false);
    Put(&expected, static_cast<std::uint8_t>(props[0].values[i]), false);
    Put(&expected, static_cast<float>(props[1].values[i]), false);
    Put(&expected, static_cast<std::int32_t>(props[2].values[i]), false);
    Put(&expected, static_cast<std::uint32_t>(props[3].values[i]), false);
    Put(&expected, props[4].values[i], false);
  }
  for (const auto& face : {std::array<int, 3>{0, 1, 2}, std::array<int, 3>{2, 1, 0}}) {
    Put(&expected, static_cast<std::uint8_t>(3), false);
    for (int id : face) Put(&expected, static_cast<std::int32_t>(id), false);
  }
  EXPECT_EQ(Slurp(path), expected);
  EXPECT_EQ(ReadPointCloud(path), points);
}

TEST_F(IoTest, WritePlyToStream) {
  const Points points = {{1, 2, 3}};
  std::stringstream s;
  WritePly(s, "mem", points, {}, {}, PlyWriteOptions{});
  EXPECT_EQ(ReadPointCloud(s, "mem.ply", CloudFormat::kAuto), points);
}

TEST_F(IoTest, WritePlyRejectsBadArguments) {
  const Points points = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  const std::string path = Path("bad.ply");
  auto write = [&](const std::vector<PlyProperty>& props,
                   const std::vector<std::array<PointId, 3>>& faces) {
    return [&, props, faces] { WritePly(path, points, props, faces); };
  };
  ExpectError(write({{"f", PlyProperty::Type::kFloat, {1, 2}}}, {}), ErrorCode::kInvalidArgument,
              {"bad.ply", "\"f\"", "2 values for 3 points"});
  ExpectError(write({}, {{0, 1, 3}}), ErrorCode::kInvalidArgument,
              {"bad.ply", "face 0", "vertex index 3 out of range"});
  ExpectError(write({{"b", PlyProperty::Type::kUChar, {0, 256, 1}}}, {}),
              ErrorCode::kInvalidArgument, {"\"b\"", "point 1", "uchar"});
  ExpectError(write({{"b", PlyProperty::Type::kUInt, {0, -1, 1}}}, {}), ErrorCode::kInvalidArgument,
              {"\"b\"", "point 1", "uint"});
  ExpectError(write({{"i", PlyProperty::Type::kInt, {0, 0.5, 1}}}, {}), ErrorCode::kInvalidArgument,
              {"\"i\"", "point 1", "not an integer"});
  ExpectError(write({{"two words", PlyProperty::Type::kFloat, {0, 0, 0}}}, {}),
              ErrorCode::kInvalidArgument, {"\"two words\""});
  ExpectError(write({{"x", PlyProperty::Type::kFloat, {0, 0, 0}}}, {}), ErrorCode::kInvalidArgument,
              {"\"x\"", "reserved"});
  ExpectError(write({{"a", PlyProperty::Type::kFloat, {0, 0, 0}},
                     {"a", PlyProperty::Type::kFloat, {0, 0, 0}}},
                    {}),
              ErrorCode::kInvalidArgument, {"\"a\"", "duplicate"});
  EXPECT_FALSE(fs::exists(path)) << "an invalid call must not leave a file";

  Points nan_points = points;
  nan_points[2].y() = std::nan("");
  ExpectError([&] { WritePly(path, nan_points); }, ErrorCode::kInvalidArgument,
              {"bad.ply", "point 2", "non-finite"});
  Points huge = points;
  huge[1].x() = 1e300;
  ExpectError([&] { WritePly(path, huge); }, ErrorCode::kInvalidArgument,
              {"point 1", "float range"});
  WritePly(path, huge, {}, {}, true);  // fine as double
  EXPECT_EQ(ReadPointCloud(path), huge);

  ExpectError([&] { WritePly(Path("no/such/dir/out.ply"), points); }, ErrorCode::kNotFound,
              {"out.ply", "cannot create"});
}

// ---------------------------------------------------------------------------------------------
// Reading PLY written by hand

TEST_F(IoTest, AsciiPlyWithExtraPropertiesAndElements) {
  const std::string path = Write("hand.ply",
                                 "ply\r\n"
                                 "format ascii 1.0\r\n"
                                 "comment made by hand\r\n"
                                 "obj_info some tool\r\n"
                                 "element camera 1\r\n"
                                 "property list uchar float params\r\n"
                                 "property int id\r\n"
                                 "element vertex 3\r\n"
                                 "property uchar red\r\n"
                                 "property float z\r\n"
                                 "property list uint8 int32 tags\r\n"
                                 "property float32 x\r\n"
                                 "property double y\r\n"
                                 "element face 1\r\n"
                                 "property list uchar int vertex_indices\r\n"
                                 "end_header\r\n"
                                 "\r\n"
                                 "4 1 2 3 4 17\r\n"
                                 "255 3.5 2 7 8 1.5 -2.5\r\n"
                                 "0 -1e2 0 +4 6\r\n"
                                 "\r\n"
                                 "12 0.0 3 1 2 3 -0 .25\r\n"
                                 "3 0 1 2\r\n");
  const Points expected = {{1.5, -2.5, 3.5}, {4, 6, -100}, {-0.0, 0.25, 0.0}};
  EXPECT_EQ(ReadPointCloud(path), expected);
}

TEST_F(IoTest, BigEndianBinaryWrittenByteByByte) {
  // A camera element (with a list) before the vertices, a list inside each vertex and a face
  // element after: exercises the per-vertex walk and skipping on both sides.
  std::string bytes =
      "ply\nformat binary_big_endian 1.0\n"
      "element camera 2\nproperty list uchar float params\nproperty short id\n"
      "element vertex 3\nproperty double x\nproperty list ushort uint8 tags\n"
      "property float y\nproperty int z\nproperty uchar flag\n"
      "element face 1\nproperty list uchar int vertex_indices\nend_header\n";
  Put(&bytes, std::uint8_t{2}, true);
  Put(&bytes, 1.0f, true);
  Put(&bytes, 2.0f, true);
  Put(&bytes, std::int16_t{-3}, true);
  Put(&bytes, std::uint8_t{0}, true);
  Put(&bytes, std::int16_t{9}, true);
  const Points expected = {{1.25, -2.5, 300000}, {-1e10, 0.125, -7}, {0, 1, 2}};
  for (std::size_t i = 0; i < expected.size(); ++i) {
    Put(&bytes, expected[i].x(), true);
    Put(&bytes, static_cast<std::uint16_t>(i), true);
    for (std::size_t t = 0; t < i; ++t) Put(&bytes, static_cast<std::uint8_t>(t), true);
    Put(&bytes, static_cast<float>(expected[i].y()), true);
    Put(&bytes, static_cast<std::int32_t>(expected[i].z()), true);
    Put(&bytes, std::uint8_t{1}, true);
  }
  Put(&bytes, std::uint8_t{3}, true);
  for (std::int32_t id : {0, 1, 2}) Put(&bytes, id, true);
  EXPECT_EQ(ReadPointCloud(Write("be.ply", bytes)), expected);
}

TEST_F(IoTest, EveryScalarTypeAndAliasInBothByteOrders) {
  struct TypeCase {
    std::vector<const char*> names;
    std::function<void(std::string*, double, bool)> put;
    Eigen::Vector3d values;
  };
  const std::vector<TypeCase> cases = {
      {{"char", "int8"},
       [](std::string* s, double v, bool be) { Put(s, static_cast<std::int8_t>(v), be); },
       {-128, 0, 127}},
      {{"uchar", "uint8"},
       [](std::string* s, double v, bool be) { Put(s, static_cast<std::uint8_t>(v), be); },
       {0, 200, 255}},
      {{"short", "int16"},
       [](std::string* s, double v, bool be) { Put(s, static_cast<std::int16_t>(v), be); },
       {-32768, 1, 32767}},
      {{"ushort", "uint16"},
       [](std::string* s, double v, bool be) { Put(s, static_cast<std::uint16_t>(v), be); },
       {0, 258, 65535}},
      {{"int", "int32"},
       [](std::string* s, double v, bool be) { Put(s, static_cast<std::int32_t>(v), be); },
       {-2147483648.0, 65536, 2147483647}},
      {{"uint", "uint32"},
       [](std::string* s, double v, bool be) { Put(s, static_cast<std::uint32_t>(v), be); },
       {0, 16777217, 4294967295.0}},
      {{"float", "float32"},
       [](std::string* s, double v, bool be) { Put(s, static_cast<float>(v), be); },
       {-1.5, 3.25e-3f, 1e30f}},
      {{"double", "float64"},
       [](std::string* s, double v, bool be) { Put(s, v, be); },
       {-1e-300, 0.1, 1e300}},
  };
  for (const auto& c : cases) {
    for (const char* type : c.names) {
      for (bool big_endian : {false, true}) {
        SCOPED_TRACE(std::string(type) + (big_endian ? " big endian" : " little endian"));
        std::string bytes = std::string("ply\nformat ") +
                            (big_endian ? "binary_big_endian" : "binary_little_endian") +
                            " 1.0\nelement vertex 2\n";
        for (const char* axis : {"x", "y", "z"})
          bytes += std::string("property ") + type + " " + axis + "\n";
        bytes += "end_header\n";
        const Eigen::Vector3d reversed(c.values.z(), c.values.y(), c.values.x());
        for (const auto& p : {c.values, reversed}) {
          for (int a = 0; a < 3; ++a) c.put(&bytes, p[a], big_endian);
        }
        const Points read = ReadPointCloud(Write(std::string("typed_") + type + ".ply", bytes));
        EXPECT_EQ(read, (Points{c.values, reversed}));
      }
    }
  }
}

TEST_F(IoTest, MixedCoordinateTypesLittleEndian) {
  std::string bytes =
      "ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty double x\n"
      "property uchar y\nproperty int z\nproperty float nx\nend_header\n";
  const Points expected = {{0.1, 7, -70000}, {-2.75, 255, 3}};
  for (const auto& p : expected) {
    Put(&bytes, p.x(), false);
    Put(&bytes, static_cast<std::uint8_t>(p.y()), false);
    Put(&bytes, static_cast<std::int32_t>(p.z()), false);
    Put(&bytes, 0.5f, false);
  }
  EXPECT_EQ(ReadPointCloud(Write("mixed.ply", bytes)), expected);
}

TEST_F(IoTest, VertexListsAcrossBufferBoundaries) {
  // 100k vertices with variable-length lists: several buffer refills inside the per-vertex walk.
  std::string bytes =
      "ply\nformat binary_little_endian 1.0\nelement vertex 100000\nproperty float x\n"
      "property list uchar int ids\nproperty float y\nproperty float z\nend_header\n";
  Points expected;
  for (int i = 0; i < 100000; ++i) {
    const Eigen::Vector3d p(i, -i, 0.5 * i);
    expected.push_back(p);
    Put(&bytes, static_cast<float>(p.x()), false);
    Put(&bytes, static_cast<std::uint8_t>(i % 5), false);
    for (int k = 0; k < i % 5; ++k) Put(&bytes, static_cast<std::int32_t>(k), false);
    Put(&bytes, static_cast<float>(p.y()), false);
    Put(&bytes, static_cast<float>(p.z()), false);
  }
  EXPECT_EQ(ReadPointCloud(Write("lists.ply", bytes)), expected);
}

// ---------------------------------------------------------------------------------------------
// XYZ and OFF

TEST_F(IoTest, XyzWithExtraColumnsCommentsAndCommas) {
  const std::string path = Write("cloud.xyz",
                                 "# x y z nx ny nz\n"
                                 "1 2 3 0 0 1\n"
                                 "\n"
                                 "   \t\n"
                                 "4.5,-6,7e1,0,1,0\r\n"
                                 "// a CloudCompare style comment\n"
                                 "\t-1\t-2\t-3 # trailing comment\n"
                                 "8, 9, 10, red, green\n"
                                 "+1 .5 5.");  // no final newline
  const Points expected = {{1, 2, 3}, {4.5, -6, 70}, {-1, -2, -3}, {8, 9, 10}, {1, 0.5, 5}};
  EXPECT_EQ(ReadPointCloud(path), expected);
}

TEST_F(IoTest, ManyXyzLinesAcrossBufferBoundaries) {
  const Points points = RandomPoints(100000, 5);
  std::ostringstream text;
  text.precision(17);
  for (const auto& p : points) text << p.x() << ' ' << p.y() << ' ' << p.z() << " 1 2 3\n";
  EXPECT_EQ(ReadPointCloud(Write("many.txt", text.str())), points);
}

TEST_F(IoTest, PtsCountLine) {
  EXPECT_EQ(ReadPointCloud(Write("scan.pts", "2\n1 2 3 -5 255 0 0\n4 5 6 -5 0 255 0\n")),
            (Points{{1, 2, 3}, {4, 5, 6}}));
  ExpectReadError(Write("short.pts", "3\n1 2 3\n4 5 6\n"), {"line 1", "says 3 points", "has 2"});
}

TEST_F(IoTest, OffWithFaces) {
  const std::string path = Write("tet.off",
                                 "OFF\n"
                                 "# a tetrahedron\n"
                                 "4 4 6\n"
                                 "0 0 0\n"
                                 "1 0 0\n"
                                 "\n"
                                 "0 1 0\n"
                                 "0 0 1  # last vertex\n"
                                 "3 0 1 2\n3 0 1 3\n3 0 2 3\n3 1 2 3\n");
  EXPECT_EQ(ReadPointCloud(path), (Points{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}}));
}

TEST_F(IoTest, OffVariants) {
  const Points tri = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  // Counts on the keyword line, colours after the coordinates.
  EXPECT_EQ(ReadPointCloud(Write("c.off",
                                 "COFF 3 1 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n"
                                 "0 1 0 0 0 255 255\n3 0 1 2\n")),
            tri);
  EXPECT_EQ(ReadPointCloud(Write("n.off",
                                 "NOFF\r\n3 1\r\n0 0 0 0 0 1\r\n1 0 0 0 0 1\r\n"
                                 "0 1 0 0 0 1\r\n3 0 1 2\r\n")),
            tri);
  EXPECT_EQ(ReadPointCloud(Write("st.off", "STOFF\n3 1 3\n0 0 0 0 0\n1 0 0 1 0\n0 1 0 0 1\n")),
            tri);
  EXPECT_EQ(ReadPointCloud(Write("dim.off", "nOFF\n3\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n")), tri);
  EXPECT_EQ(ReadPointCloud(Write("h.off", "4OFF\n3 0 0\n0 0 0 1\n2 0 0 2\n0 4 0 4\n")), tri);
  // The keyword is optional when the extension says OFF.
  EXPECT_EQ(ReadPointCloud(Write("bare.off", "3 1 3\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")), tri);
}

TEST_F(IoTest, DetectsFormatFromContentThenExtension) {
  // Content wins over a misleading extension.
  std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
      "property float y\nproperty float z\nend_header\n1 2 3\n";
  EXPECT_EQ(ReadPointCloud(Write("really_ply.txt", ply)), (Points{{1, 2, 3}}));
  EXPECT_EQ(ReadPointCloud(Write("really_off.xyz", "OFF\n1 0 0\n1 2 3\n")), (Points{{1, 2, 3}}));
  // No known extension: numbers mean XYZ.
  EXPECT_EQ(ReadPointCloud(Write("upload", "1 2 3\n")), (Points{{1, 2, 3}}));
  EXPECT_EQ(ReadPointCloud(Write("upload.bin", "\xEF\xBB\xBF# bom\n1,2,3\n")), (Points{{1, 2, 3}}));
  // An explicit format is obeyed.
  ExpectError([&] { ReadPointCloud(Write("x.xyz", "1 2 3\n"), CloudFormat::kPly); },
              ErrorCode::kInvalidArgument, {"x.xyz", "line 1", "\"ply\""});
  // Streams too.
  std::istringstream in(ply);
  EXPECT_EQ(ReadPointCloud(in, "stream", CloudFormat::kAuto), (Points{{1, 2, 3}}));
  ExpectReadError(Write("mystery.dat", "hello world\n"), {"line 1", "unknown format"});
}

// ---------------------------------------------------------------------------------------------
// Errors

const char kXyzHeader[] =
    "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
    "property float z\nend_header\n";

TEST_F(IoTest, MissingFileIsNotFound) {
  ExpectReadError(Path("absent.ply"), {"cannot open", "No such file"}, ErrorCode::kNotFound);
  ExpectReadError(dir_.string(), {"directory"}, ErrorCode::kNotFound);
}

TEST_F(IoTest, EmptyFiles) {
  ExpectReadError(Write("empty.ply", ""), {"empty"});
  ExpectReadError(Write("empty.xyz", ""), {"empty"});
  ExpectReadError(Write("empty.off", ""), {"empty"});
  ExpectReadError(Write("comments.xyz", "# nothing\n\n"), {"no points"});
  ExpectReadError(Write("zero.ply",
                        "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n"
                        "property float y\nproperty float z\nend_header\n"),
                  {"line 3", "no points"});
  ExpectReadError(Write("zero.off", "OFF\n0 0 0\n"), {"line 2", "no points"});
}

TEST_F(IoTest, TruncatedBinaryNamesTheByteOffset) {
  const Points points = RandomPoints(100, 6);
  const std::string full = Path("full.ply");
  WritePly(full, points);
  const std::string bytes = Slurp(full);
  const std::size_t header = bytes.find("end_header\n") + 11;
  // Cut 4 bytes into vertex 41: 8 bytes of it missing, the data ends at `cut`.
  const std::size_t cut = header + 41 * 12 + 4;
  ExpectReadError(
      Write("cut.ply", bytes.substr(0, cut)),
      {"byte " + std::to_string(cut), "truncated vertex 41 of 100", "expected 8 more bytes"});
  // Cut at a vertex boundary.
  const std::size_t boundary = header + 99 * 12;
  ExpectReadError(
      Write("cut99.ply", bytes.substr(0, boundary)),
      {"byte " + std::to_string(boundary), "truncated vertex 99 of 100", "expected 12 more bytes"});
  // Truncated inside an element before the vertices.
  std::string pre =
      "ply\nformat binary_little_endian 1.0\nelement meta 4\nproperty int a\n"
      "element vertex 1\nproperty float x\nproperty float y\nproperty float z\n"
      "end_header\n";
  const std::size_t pre_header = pre.size();
  pre += std::string(10, '\0');
  ExpectReadError(Write("pre.ply", pre), {"byte " + std::to_string(pre_header + 10),
                                          "element \"meta\"", "expected 6 more bytes"});
}

TEST_F(IoTest, TooManyBinaryVerticesIsAnError) {
  const std::string path = Path("extra.ply");
  WritePly(path, Points(10, Eigen::Vector3d(1.5, 1.5, 1.5)));  // no byte of 1.5f is whitespace
  std::string bytes = Slurp(path);
  const std::size_t end = bytes.size();
  bytes.replace(bytes.find("vertex 10"), 9, "vertex 9 ");
  ExpectReadError(Write("extra.ply", bytes),
                  {"byte " + std::to_string(end - 12), "after the last"});
}

TEST_F(IoTest, WrongVertexCountInAscii) {
  // Header says 3, the file has 2: the error names the line after the last one.
  ExpectReadError(Write("short.ply", std::string(kXyzHeader) + "1 2 3\n4 5 6\n"),
                  {"line 10", "file ends after 2 of 3 vertices"});
  // Header says 3, the file has 4.
  ExpectReadError(Write("long.ply", std::string(kXyzHeader) + "1 2 3\n4 5 6\n7 8 9\n\n1 1 1\n"),
                  {"line 12", "after the last of the 3 vertices"});
  // A vertex line with a missing value.
  ExpectReadError(Write("few.ply", std::string(kXyzHeader) + "1 2 3\n4 5\n7 8 9\n"),
                  {"line 9", "vertex 1", "expected 3 values (x y z), got 2"});
  // Wrong count in OFF.
  ExpectReadError(Write("short.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n"),
                  {"line 5", "file ends after 2 of 3 vertices"});
}

TEST_F(IoTest, NonNumericTokenNamesTheLine) {
  ExpectReadError(Write("cloud.xyz", "# header\n1 2 3\n\n4 5 6\n7 8 9\n10 11 12\n1.0 abc\n"),
                  {"line 7", "expected 3 numbers (x y z), got \"1.0 abc\""});
  ExpectReadError(Write("glued.xyz", "1 2 3\n1 2 3abc\n"), {"line 2", "expected 3 numbers"});
  ExpectReadError(Write("hex.xyz", "1 2 0x3\n"), {"line 1", "expected 3 numbers"});
  ExpectReadError(Write("word.ply", std::string(kXyzHeader) + "1 2 3\n4 five 6\n7 8 9\n"),
                  {"line 9", "vertex 1", "property \"y\"", "\"five\" is not a number"});
  ExpectReadError(Write("word.off", "OFF\n2 0 0\n1 2 3\n1 two 3\n"),
                  {"line 4", "vertex 1", "expected 3 numbers"});
}

TEST_F(IoTest, NanAndInfCoordinates) {
  ExpectReadError(Write("nan.xyz", "1 2 3\nnan 2 3\n"), {"line 2", "point 1", "non-finite"});
  ExpectReadError(Write("inf.xyz", "1 2 3\n4 5 6\n1 -inf 3\n"),
                  {"line 3", "point 2", "non-finite"});
  ExpectReadError(Write("overflow.xyz", "1 2 1e999\n"), {"line 1", "point 0", "non-finite"});
  ExpectReadError(Write("nan.ply", std::string(kXyzHeader) + "1 2 3\n4 5 6\n7 NaN 9\n"),
                  {"line 10", "vertex 2", "non-finite"});
  ExpectReadError(Write("inf.off", "OFF\n1 0 0\ninf 0 0\n"), {"line 3", "vertex 0", "non-finite"});

  // Binary: the offset of the vertex is named.
  std::string bytes =
      "ply\nformat binary_little_endian 1.0\nelement vertex 6\nproperty float x\n"
      "property float y\nproperty float z\nend_header\n";
  const std::size_t header = bytes.size();
  for (int i = 0; i < 18; ++i) {
    Put(&bytes, i == 16 ? std::numeric_limits<float>::infinity() : 1.0f, false);
  }
  ExpectReadError(Write("inf.ply", bytes),
                  {"byte " + std::to_string(header + 5 * 12), "vertex 5", "non-finite"});
  bytes = bytes.substr(0, header);
  for (int i = 0; i < 18; ++i) Put(&bytes, i == 0 ? std::nanf("") : 1.0f, false);
  ExpectReadError(Write("nan.ply", bytes), {"byte " + std::to_string(header), "vertex 0"});
  // Tiny values are not errors.
  EXPECT_EQ(ReadPointCloud(Write("tiny.xyz", "1e-400 0 0\n")), (Points{{0, 0, 0}}));
}

TEST_F(IoTest, HeaderErrors) {
  ExpectReadError(Write("noy.ply",
                        "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                        "property float z\nend_header\n1 2\n"),
                  {"line 3", "no property \"y\"", "x z"});
  ExpectReadError(Write("fmt.ply", "ply\nformat binary_middle_endian 1.0\nend_header\n"),
                  {"line 2", "unknown PLY format \"binary_middle_endian\""});
  ExpectReadError(Write("ver.ply", "ply\nformat ascii 2.0\nend_header\n"), {"line 2", "version"});
  ExpectReadError(Write("nofmt.ply",
                        "ply\nelement vertex 1\nproperty float x\nproperty float y\n"
                        "property float z\nend_header\n1 2 3\n"),
                  {"no \"format\" line"});
  ExpectReadError(Write("type.ply",
                        "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                        "property float128 y\n"),
                  {"line 5", "unknown PLY type \"float128\""});
  ExpectReadError(Write("listxyz.ply",
                        "ply\nformat ascii 1.0\nelement vertex 1\n"
                        "property list uchar float x\nproperty float y\n"
                        "property float z\nend_header\n1 2 2 3\n"),
                  {"line 3", "\"x\" is a list"});
  ExpectReadError(Write("listcount.ply",
                        "ply\nformat ascii 1.0\nelement vertex 1\n"
                        "property list float float n\n"),
                  {"line 4", "not an integer PLY type"});
  ExpectReadError(Write("count.ply", "ply\nformat ascii 1.0\nelement vertex -3\n"),
                  {"line 3", "\"-3\" is not a non-negative integer"});
  ExpectReadError(Write("orphan.ply", "ply\nformat ascii 1.0\nproperty float x\n"),
                  {"line 3", "before any \"element\""});
  ExpectReadError(Write("novertex.ply",
                        "ply\nformat ascii 1.0\nelement face 0\n"
                        "property list uchar int vertex_indices\nend_header\n"),
                  {"no \"vertex\" element"});
  ExpectReadError(Write("magic.ply", "PLY\nformat ascii 1.0\n"), {"line 1", "\"ply\""});
  ExpectReadError(Write("huge.ply",
                        "ply\nformat ascii 1.0\nelement vertex 5000000000\n"
                        "property float x\nproperty float y\nproperty float z\n"
                        "end_header\n"),
                  {"line 3", "32-bit"}, ErrorCode::kResourceExhausted);
  ExpectReadError(Write("binoff.off", "OFF BINARY\n"), {"line 1", "binary OFF"});
  ExpectReadError(Write("dim4.off", "nOFF\n4 1 0 0\n1 2 3 4\n"), {"line 2", "dimension 4"});
}

TEST_F(IoTest, HeaderWithoutEndHeader) {
  // The file ends in the header.
  ExpectReadError(Write("eof.ply",
                        "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                        "property float y\nproperty float z\n"),
                  {"line 6", "no \"end_header\""});
  // Data follows the properties directly.
  ExpectReadError(Write("data.ply",
                        "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                        "property float y\nproperty float z\n1 2 3\n"),
                  {"line 7", "\"1 2 3\"", "end_header"});
  // Binary data without a newline for more than a MiB.
  ExpectReadError(Write("junk.ply", "ply\nformat binary_little_endian 1.0\n" +
                                        std::string(std::size_t{3} << 20, '\x01')),
                  {"line 3", "longer than"});
}

TEST_F(IoTest, BinaryListErrors) {
  std::string bytes =
      "ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\n"
      "property float y\nproperty float z\nproperty list char int ids\nend_header\n";
  for (int i = 0; i < 3; ++i) Put(&bytes, 1.0f, false);
  Put(&bytes, std::int8_t{-1}, false);
  ExpectReadError(Write("neg.ply", bytes), {"vertex 0 of 2", "negative count"});
  bytes.pop_back();
  Put(&bytes, std::int8_t{2}, false);
  Put(&bytes, std::int32_t{7}, false);
  ExpectReadError(Write("listcut.ply", bytes),
                  {"byte " + std::to_string(bytes.size()), "vertex 0 of 2", "4 more bytes"});
}

TEST_F(IoTest, CorruptInputOnlyEverThrowsError) {
  // Every truncation and many random byte changes of small valid files: the reader returns points
  // or throws ptsil::Error, nothing else (run under the sanitizers, it also must not misbehave).
  std::string binary =
      "ply\nformat binary_big_endian 1.0\nelement meta 1\nproperty list uint int v\n"
      "element vertex 3\nproperty float x\nproperty list uchar uint ids\nproperty double y\n"
      "property short z\nend_header\n";
  Put(&binary, std::uint32_t{2}, true);
  Put(&binary, std::int32_t{5}, true);
  Put(&binary, std::int32_t{6}, true);
  for (int i = 0; i < 3; ++i) {
    Put(&binary, 1.0f * i, true);
    Put(&binary, static_cast<std::uint8_t>(i), true);
    for (int k = 0; k < i; ++k) Put(&binary, static_cast<std::uint32_t>(k), true);
    Put(&binary, 2.0 * i, true);
    Put(&binary, static_cast<std::int16_t>(-i), true);
  }
  const std::vector<std::pair<std::string, std::string>> files = {
      {"b.ply", binary},
      {"a.ply", std::string(kXyzHeader) + "1 2 3\n4 5 6\n7 8 9\n"},
      {"o.off", "COFF\n3 1 0\n0 0 0 1 1 1\n1 0 0 1 1 1\n0 1 0 1 1 1\n3 0 1 2\n"},
      {"x.xyz", "3\n1,2,3\n# c\n4 5 6 7\n8 9 10\n"}};
  std::mt19937 rng(8);
  const char kNasty[] = {'\0', '\n', '\r', ' ', '#', ',', '-', '+', '.', 'e', '9', '\xff', '\x80'};
  int outcomes[2] = {0, 0};
  auto read = [&](const std::string& name, const std::string& bytes) {
    std::istringstream in(bytes);
    try {
      ReadPointCloud(in, name, CloudFormat::kAuto);
      ++outcomes[0];
    } catch (const Error& e) {
      ++outcomes[1];
      EXPECT_EQ(std::string(e.what()).rfind(name + ": ", 0), 0u) << e.what();
    } catch (const std::exception& e) {
      ADD_FAILURE() << name << ": unexpected exception " << e.what();
    }
  };
  for (const auto& [name, bytes] : files) {
    ASSERT_NO_THROW(read(name, bytes));
    EXPECT_EQ(outcomes[1], 0) << name << " must be valid before it is damaged";
    for (std::size_t len = 0; len < bytes.size(); ++len) read(name, bytes.substr(0, len));
    for (int trial = 0; trial < 2000; ++trial) {
      std::string damaged = bytes;
      const int edits = 1 + static_cast<int>(rng() % 3);
      for (int k = 0; k < edits; ++k) {
        const std::size_t at = rng() % damaged.size();
        damaged[at] = rng() % 2 ? static_cast<char>(rng()) : kNasty[rng() % sizeof(kNasty)];
      }
      read(name, damaged);
    }
    outcomes[1] = 0;
  }
}

}  // namespace
}  // namespace ptsil
