// OFF and OBJ readers: line-based, every number checked, every index range-checked.
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>

#include "mbasic/common/head_model.hpp"

namespace mbasic {
namespace {

Error parse_fail(const std::string& what, std::size_t line) {
  return make_error(ErrorCode::parse_error, what + " (line " + std::to_string(line) + ")");
}

// Splits a line into whitespace-separated tokens, dropping a trailing '#' comment.
std::vector<std::string_view> tokens(std::string_view line) {
  if (auto hash = line.find('#'); hash != std::string_view::npos) line = line.substr(0, hash);
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && std::isspace(static_cast<unsigned char>(line[i]))) ++i;
    const std::size_t start = i;
    while (i < line.size() && !std::isspace(static_cast<unsigned char>(line[i]))) ++i;
    if (i > start) out.push_back(line.substr(start, i - start));
  }
  return out;
}

bool to_double(std::string_view s, double& v) {
#if defined(__EMSCRIPTEN__)
  // Emscripten 3.1.6's libc++ has no floating-point from_chars: strtod in its C locale, on a
  // copy that ends where the token does.
  if (s.empty() || s.size() > 64 || std::isspace(static_cast<unsigned char>(s[0]))) return false;
  char buf[65];
  s.copy(buf, s.size());
  buf[s.size()] = 0;
  char* end = nullptr;
  v = std::strtod(buf, &end);
  return end == buf + s.size() && std::isfinite(v);
#else
  // std::from_chars for double is in libstdc++ 11+.
  const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  return ec == std::errc{} && p == s.data() + s.size() && std::isfinite(v);
#endif
}

bool to_long(std::string_view s, long long& v) {
  const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  return ec == std::errc{} && p == s.data() + s.size();
}

struct LineReader {
  std::string_view text;
  std::size_t pos = 0, number = 0;
  // The next line with at least one token; false at the end.
  bool next(std::vector<std::string_view>& out) {
    while (pos < text.size()) {
      const std::size_t end = text.find('\n', pos);
      const std::string_view line =
          text.substr(pos, end == std::string_view::npos ? std::string_view::npos : end - pos);
      pos = end == std::string_view::npos ? text.size() : end + 1;
      ++number;
      out = tokens(line);
      if (!out.empty()) return true;
    }
    return false;
  }
};

Result<void> add_polygon(RawMesh& mesh, const std::vector<std::uint32_t>& poly, std::size_t line,
                         const MeshLimits& limits) {
  if (poly.size() < 3) return parse_fail("face with fewer than 3 vertices", line);
  for (std::size_t k = 1; k + 1 < poly.size(); ++k) {
    if (mesh.triangles.size() >= limits.max_triangles) return parse_fail("more triangles than the limit", line);
    mesh.triangles.push_back({poly[0], poly[k], poly[k + 1]});
  }
  return {};
}

}  // namespace

Result<RawMesh> parse_off(std::string_view text, const MeshLimits& limits) {
  LineReader r{text};
  std::vector<std::string_view> t;
  if (!r.next(t) || t[0].substr(0, 3) != "OFF")
    return make_error(ErrorCode::parse_error, "OFF: the file does not start with \"OFF\"");
  t.erase(t.begin());
  if (t.empty() && !r.next(t)) return parse_fail("OFF: missing vertex and face counts", r.number);
  long long nv = 0, nf = 0;
  if (t.size() < 2 || !to_long(t[0], nv) || !to_long(t[1], nf) || nv < 3 || nf < 1)
    return parse_fail("OFF: bad vertex/face counts", r.number);
  if (static_cast<std::size_t>(nv) > limits.max_vertices)
    return parse_fail("OFF: more vertices than the limit", r.number);
  if (static_cast<std::size_t>(nf) > limits.max_triangles)
    return parse_fail("OFF: more faces than the limit", r.number);
  RawMesh mesh;
  mesh.positions.reserve(static_cast<std::size_t>(nv));
  for (long long i = 0; i < nv; ++i) {
    if (!r.next(t)) return parse_fail("OFF: file ends inside the vertex list", r.number);
    Vec3 p;
    if (t.size() < 3 || !to_double(t[0], p.x) || !to_double(t[1], p.y) || !to_double(t[2], p.z))
      return parse_fail("OFF: vertex needs three finite numbers", r.number);
    mesh.positions.push_back(p);
  }
  std::vector<std::uint32_t> poly;
  for (long long f = 0; f < nf; ++f) {
    if (!r.next(t)) return parse_fail("OFF: file ends inside the face list", r.number);
    long long n = 0;
    if (!to_long(t[0], n) || n < 3 || static_cast<std::size_t>(n) + 1 > t.size())
      return parse_fail("OFF: face needs a vertex count >= 3 and that many indices", r.number);
    poly.clear();
    for (long long k = 1; k <= n; ++k) {
      long long idx = 0;
      if (!to_long(t[static_cast<std::size_t>(k)], idx) || idx < 0 || idx >= nv)
        return parse_fail("OFF: vertex index out of range", r.number);
      poly.push_back(static_cast<std::uint32_t>(idx));
    }
    if (auto ok = add_polygon(mesh, poly, r.number, limits); !ok) return ok.error();
  }
  return mesh;
}

Result<RawMesh> parse_obj(std::string_view text, const MeshLimits& limits) {
  LineReader r{text};
  std::vector<std::string_view> t;
  RawMesh mesh;
  std::vector<std::uint32_t> poly;
  while (r.next(t)) {
    if (t[0] == "v") {
      Vec3 p;
      if (t.size() < 4 || !to_double(t[1], p.x) || !to_double(t[2], p.y) || !to_double(t[3], p.z))
        return parse_fail("OBJ: vertex needs three finite numbers", r.number);
      if (mesh.positions.size() >= limits.max_vertices)
        return parse_fail("OBJ: more vertices than the limit", r.number);
      mesh.positions.push_back(p);
    } else if (t[0] == "f") {
      poly.clear();
      for (std::size_t k = 1; k < t.size(); ++k) {
        const auto slash = t[k].find('/');
        long long idx = 0;
        if (!to_long(t[k].substr(0, slash), idx) || idx == 0) return parse_fail("OBJ: bad face index", r.number);
        const long long n = static_cast<long long>(mesh.positions.size());
        const long long zero_based = idx > 0 ? idx - 1 : n + idx;
        if (zero_based < 0 || zero_based >= n) return parse_fail("OBJ: face index out of range", r.number);
        poly.push_back(static_cast<std::uint32_t>(zero_based));
      }
      if (auto ok = add_polygon(mesh, poly, r.number, limits); !ok) return ok.error();
    }
    // Other statements (vt, vn, g, o, s, usemtl, mtllib) carry nothing the import needs.
  }
  if (mesh.positions.size() < 3 || mesh.triangles.empty())
    return make_error(ErrorCode::parse_error, "OBJ: no vertices or no faces");
  return mesh;
}

Result<RawMesh> load_mesh(const std::string& path, const MeshLimits& limits) {
  auto ends_with = [&](const char* ext) {
    const std::size_t n = std::char_traits<char>::length(ext);
    if (path.size() < n) return false;
    for (std::size_t i = 0; i < n; ++i)
      if (std::tolower(static_cast<unsigned char>(path[path.size() - n + i])) != ext[i]) return false;
    return true;
  };
  if (!ends_with(".off") && !ends_with(".obj")) {
    auto parts = load_mesh_parts(path, limits);
    if (!parts) return parts.error();
    RawMesh all;
    for (const auto& part : *parts) {
      const auto base = static_cast<std::uint32_t>(all.positions.size());
      all.positions.insert(all.positions.end(), part.mesh.positions.begin(), part.mesh.positions.end());
      for (auto t : part.mesh.triangles) all.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
    }
    return all;
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return make_error(ErrorCode::io_error, "mesh " + path + ": cannot be read");
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string text = ss.str();
  Result<RawMesh> mesh = ends_with(".off") ? parse_off(text, limits) : parse_obj(text, limits);
  if (!mesh) return make_error(mesh.error().code, "mesh " + path + ": " + mesh.error().message);
  return mesh;
}

std::string to_obj(const RawMesh& mesh) {
  std::string out;
  out.reserve(mesh.positions.size() * 60 + mesh.triangles.size() * 24);
  char line[128];
  for (const auto& p : mesh.positions) {
    std::snprintf(line, sizeof line, "v %.17g %.17g %.17g\n", p.x, p.y, p.z);
    out += line;
  }
  for (const auto& t : mesh.triangles) {
    std::snprintf(line, sizeof line, "f %u %u %u\n", t[0] + 1, t[1] + 1, t[2] + 1);
    out += line;
  }
  return out;
}

}  // namespace mbasic
