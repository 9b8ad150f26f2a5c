#pragma once

// Shared by the picture tests: decoding PNG files back with cairo, checking SVG files for
// well-formed XML and their size, and parsing PLY / OBJ line files.

#include <cairo.h>

#include <array>
#include <cctype>
#include <cstdint>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "ptsil/cloud.h"

namespace ptsil::testing {

/// A decoded PNG as 8-bit luminance, row-major; width = height = 0 when it does not decode.
struct Gray {
  int width = 0, height = 0;
  std::vector<std::uint8_t> value;
  std::uint8_t at(int x, int y) const { return value[std::size_t(y) * width + x]; }
};

inline Gray ReadPng(const std::string& path) {
  Gray g;
  cairo_surface_t* s = cairo_image_surface_create_from_png(path.c_str());
  if (cairo_surface_status(s) == CAIRO_STATUS_SUCCESS) {
    cairo_surface_flush(s);
    g.width = cairo_image_surface_get_width(s);
    g.height = cairo_image_surface_get_height(s);
    const int stride = cairo_image_surface_get_stride(s);
    const unsigned char* data = cairo_image_surface_get_data(s);
    const cairo_format_t format = cairo_image_surface_get_format(s);
    g.value.resize(std::size_t(g.width) * g.height);
    for (int y = 0; y < g.height; ++y) {
      for (int x = 0; x < g.width; ++x) {
        std::uint32_t px = 0xffffffff;
        if (format == CAIRO_FORMAT_ARGB32 || format == CAIRO_FORMAT_RGB24) {
          px = reinterpret_cast<const std::uint32_t*>(data + std::size_t(y) * stride)[x];
        }
        const int r = (px >> 16) & 255, gr = (px >> 8) & 255, b = px & 255;
        g.value[std::size_t(y) * g.width + x] = static_cast<std::uint8_t>((r + gr + b) / 3);
      }
    }
  }
  cairo_surface_destroy(s);
  return g;
}

inline std::string ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

/// The root element of a well-formed XML document: its name and attributes. Empty name and
/// `error` set when the document is not well-formed (unbalanced or mismatched tags, malformed
/// attributes, bad entity, text outside the root, no or two roots).
struct XmlRoot {
  std::string name;
  std::map<std::string, std::string> attributes;
  std::string error;
};

inline XmlRoot ParseXml(const std::string& xml) {
  XmlRoot root;
  std::vector<std::string> open;
  int roots = 0;
  std::size_t i = 0;
  auto fail = [&](const std::string& why) {
    root.name.clear();
    root.error = why + " at byte " + std::to_string(i);
    return root;
  };
  auto name_char = [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == ':' || c == '-' ||
           c == '.';
  };
  auto skip_to = [&](const std::string& end) {
    const std::size_t at = xml.find(end, i);
    if (at == std::string::npos) return false;
    i = at + end.size();
    return true;
  };
  while (i < xml.size()) {
    if (xml[i] != '<') {
      if (open.empty() && !std::isspace(static_cast<unsigned char>(xml[i]))) {
        return fail("text outside the root element");
      }
      if (xml[i] == '&') {
        const std::size_t semi = xml.find(';', i);
        if (semi == std::string::npos || semi - i > 10 || semi == i + 1) return fail("bad entity");
      }
      ++i;
      continue;
    }
    if (xml.compare(i, 4, "<!--") == 0) {
      if (!skip_to("-->")) return fail("unterminated comment");
    } else if (xml.compare(i, 9, "<![CDATA[") == 0) {
      if (!skip_to("]]>")) return fail("unterminated CDATA");
    } else if (xml.compare(i, 2, "<?") == 0) {
      if (!skip_to("?>")) return fail("unterminated processing instruction");
    } else if (xml.compare(i, 2, "<!") == 0) {
      if (!skip_to(">")) return fail("unterminated declaration");
    } else if (xml.compare(i, 2, "</") == 0) {
      i += 2;
      const std::size_t start = i;
      while (i < xml.size() && name_char(xml[i])) ++i;
      const std::string name = xml.substr(start, i - start);
      while (i < xml.size() && std::isspace(static_cast<unsigned char>(xml[i]))) ++i;
      if (i >= xml.size() || xml[i] != '>') return fail("malformed end tag");
      ++i;
      if (open.empty() || open.back() != name) return fail("mismatched end tag </" + name + ">");
      open.pop_back();
    } else {
      ++i;
      const std::size_t start = i;
      while (i < xml.size() && name_char(xml[i])) ++i;
      const std::string name = xml.substr(start, i - start);
      if (name.empty()) return fail("empty tag name");
      std::map<std::string, std::string> attributes;
      bool self_closing = false;
      for (;;) {
        while (i < xml.size() && std::isspace(static_cast<unsigned char>(xml[i]))) ++i;
        if (i >= xml.size()) return fail("unterminated tag <" + name);
        if (xml[i] == '>') {
          ++i;
          break;
        }
        if (xml.compare(i, 2, "/>") == 0) {
          i += 2;
          self_closing = true;
          break;
        }
        const std::size_t a = i;
        while (i < xml.size() && name_char(xml[i])) ++i;
        const std::string attribute = xml.substr(a, i - a);
        if (attribute.empty() || i >= xml.size() || xml[i] != '=') {
          return fail("malformed attribute in <" + name);
        }
        ++i;
        if (i >= xml.size() || (xml[i] != '"' && xml[i] != '\'')) {
          return fail("unquoted attribute " + attribute);
        }
        const char quote = xml[i++];
        const std::size_t end = xml.find(quote, i);
        if (end == std::string::npos) return fail("unterminated attribute " + attribute);
        if (xml.substr(i, end - i).find('<') != std::string::npos) {
          return fail("'<' in attribute " + attribute);
        }
        if (attributes.count(attribute)) return fail("duplicate attribute " + attribute);
        attributes[attribute] = xml.substr(i, end - i);
        i = end + 1;
      }
      if (open.empty()) {
        if (++roots > 1) return fail("a second root element <" + name + ">");
        root.name = name;
        root.attributes = attributes;
      }
      if (!self_closing) open.push_back(name);
    }
  }
  if (!open.empty()) return fail("unclosed element <" + open.back() + ">");
  if (roots == 0) return fail("no root element");
  return root;
}

/// A parsed line file: its vertices and edges (0-based vertex indices), with each edge's kind
/// ("silhouette", "boundary", "feature") from the PLY colour or the OBJ group.
struct LineFile {
  Points vertices;
  std::vector<std::array<std::uint32_t, 2>> edges;
  std::vector<std::string> kinds;
  std::string error;
};

inline std::string KindOfColour(int r, int g, int b) {
  if (r == 0 && g == 0 && b == 0) return "silhouette";
  if (b > r) return "boundary";
  return "feature";
}

/// Parses an ASCII PLY with `element vertex` (x y z first) and `element edge` (vertex1 vertex2
/// red green blue), checking the counts and every index.
inline LineFile ParsePlyLines(const std::string& path) {
  LineFile f;
  std::istringstream in(ReadText(path));
  std::string line;
  std::size_t vertices = 0, edges = 0;
  std::vector<std::string> edge_properties;
  std::string element;
  if (!std::getline(in, line) || line != "ply") return f.error = "no 'ply' magic", f;
  while (std::getline(in, line) && line != "end_header") {
    std::istringstream t(line);
    std::string word;
    t >> word;
    if (word == "format" && line != "format ascii 1.0") return f.error = "not ascii: " + line, f;
    if (word == "element") {
      std::size_t count = 0;
      t >> element >> count;
      (element == "vertex" ? vertices : edges) = count;
    }
    if (word == "property" && element == "edge") {
      std::string type, name;
      t >> type >> name;
      edge_properties.push_back(name);
    }
  }
  if (line != "end_header") return f.error = "no end_header", f;
  const std::vector<std::string> expected = {"vertex1", "vertex2", "red", "green", "blue"};
  if (edge_properties != expected) return f.error = "unexpected edge properties", f;
  for (std::size_t i = 0; i < vertices; ++i) {
    double x, y, z;
    if (!(in >> x >> y >> z)) return f.error = "vertex " + std::to_string(i) + " unreadable", f;
    f.vertices.emplace_back(x, y, z);
  }
  for (std::size_t i = 0; i < edges; ++i) {
    long a, b;
    int r, g, bl;
    if (!(in >> a >> b >> r >> g >> bl)) return f.error = "edge " + std::to_string(i), f;
    if (a < 0 || b < 0 || a >= long(vertices) || b >= long(vertices)) {
      return f.error = "edge " + std::to_string(i) + " index out of range", f;
    }
    f.edges.push_back({std::uint32_t(a), std::uint32_t(b)});
    f.kinds.push_back(KindOfColour(r, g, bl));
  }
  std::string rest;
  if (in >> rest) return f.error = "trailing data '" + rest + "'", f;
  return f;
}

/// Parses an OBJ of `v x y z`, `g NAME` and `l a b` (1-based) lines.
inline LineFile ParseObjLines(const std::string& path) {
  LineFile f;
  std::istringstream in(ReadText(path));
  std::string line, group;
  std::vector<std::array<long, 2>> raw;
  while (std::getline(in, line)) {
    std::istringstream t(line);
    std::string word;
    if (!(t >> word) || word[0] == '#') continue;
    if (word == "v") {
      double x, y, z;
      if (!(t >> x >> y >> z)) return f.error = "bad v line: " + line, f;
      f.vertices.emplace_back(x, y, z);
    } else if (word == "g") {
      t >> group;
    } else if (word == "l") {
      long a, b;
      std::string extra;
      if (!(t >> a >> b) || (t >> extra)) return f.error = "bad l line: " + line, f;
      raw.push_back({a, b});
      f.kinds.push_back(group);
    } else {
      return f.error = "unexpected line: " + line, f;
    }
  }
  for (const auto& [a, b] : raw) {
    if (a < 1 || b < 1 || a > long(f.vertices.size()) || b > long(f.vertices.size())) {
      return f.error = "l index out of range", f;
    }
    f.edges.push_back({std::uint32_t(a - 1), std::uint32_t(b - 1)});
  }
  return f;
}

}  // namespace ptsil::testing
