#include "core/io/off_reader.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <vector>

#include "core/io/polygon_triangulation.h"
#include "core/io/text_scanner.h"

namespace flexi {

namespace {

using namespace io_detail;

constexpr int64_t kInt32Max = std::numeric_limits<int32_t>::max();

// Yields the non-blank, non-comment lines of a text with their 1-based line numbers.
class LineCursor {
 public:
  explicit LineCursor(std::string_view text) : p_(text.data()), end_(text.data() + text.size()) {}

  // Next line with content (comment stripped) in [*begin, *end); false at the end of the text.
  bool next(const char** begin, const char** end) {
    while (p_ < end_) {
      ++line_;
      const char* eol = static_cast<const char*>(std::memchr(p_, '\n', static_cast<size_t>(end_ - p_)));
      if (eol == nullptr) eol = end_;
      const char* b = skipBlanks(p_, eol);
      const char* e = static_cast<const char*>(std::memchr(b, '#', static_cast<size_t>(eol - b)));
      if (e == nullptr) e = eol;
      p_ = eol == end_ ? end_ : eol + 1;
      if (skipBlanks(b, e) != e) {
        *begin = b;
        *end = e;
        return true;
      }
    }
    return false;
  }
  int64_t line() const { return line_; }
  size_t remainingBytes() const { return static_cast<size_t>(end_ - p_); }

 private:
  const char* p_;
  const char* end_;
  int64_t line_ = 0;
};

class OffParser {
 public:
  OffParser(std::string_view text, std::string_view name, const MeshReadOptions& options)
      : cursor_(text), name_(name), options_(options) {}
  Expected<Mesh> parse();

 private:
  Status error(const std::string& what) const {
    return parseError(name_ + ":" + std::to_string(cursor_.line()) + ": " + what);
  }
  Status parseHeader(const char** p, const char* end);
  Status parseCounts(const char* p, const char* end);
  Status parseVertex(const char* p, const char* end, double* xyz);
  Status parseFace(const char* p, const char* end);

  LineCursor cursor_;
  std::string name_;
  MeshReadOptions options_;
  int64_t num_vertices_ = -1, num_faces_ = -1;
  std::vector<double> positions_;
  std::vector<int32_t> faces_, source_face_;
  int32_t face_ = 0;
  bool all_triangles_ = true;
  std::vector<int32_t> polygon_;
  std::vector<Eigen::Vector3d> polygon_points_;
  std::vector<std::array<int32_t, 3>> polygon_triangles_;
};

// Keyword [ST][C][N][4][n]OFF, optionally followed by counts or BINARY on the same line.
Status OffParser::parseHeader(const char** p, const char* end) {
  const char* key_end = skipToken(*p, end);
  std::string_view key(*p, static_cast<size_t>(key_end - *p));
  auto eat = [&](std::string_view prefix) {
    if (key.substr(0, prefix.size()) != prefix) return false;
    key.remove_prefix(prefix.size());
    return true;
  };
  eat("ST");
  eat("C");
  eat("N");
  const bool four_d = eat("4");
  const bool n_dim = key.size() > 3 && eat("n");
  if (key != "OFF") return error("missing OFF header (found " + quoted(std::string_view(*p, key_end - *p)) + ")");
  if (four_d || n_dim)
    return unimplemented(name_ + ":" + std::to_string(cursor_.line()) + ": 4D / nD OFF is not supported");
  *p = skipBlanks(key_end, end);
  if (*p != end && std::string_view(*p, static_cast<size_t>(skipToken(*p, end) - *p)) == "BINARY")
    return unimplemented(name_ + ":" + std::to_string(cursor_.line()) + ": binary OFF is not supported");
  return Status::ok();
}

Status OffParser::parseCounts(const char* p, const char* end) {
  int64_t counts[3] = {0, 0, 0};
  int found = 0;
  for (p = skipBlanks(p, end); p != end && found < 3; p = skipBlanks(p, end), ++found) {
    const char* te = skipToken(p, end);
    const std::string_view token(p, static_cast<size_t>(te - p));
    if (!parseInt64(token, &counts[found]) || counts[found] < 0)
      return error("element count " + quoted(token) + " is not a non-negative integer");
    p = te;
  }
  if (found < 2) return error("expected \"#vertices #faces [#edges]\", found " + std::to_string(found) + " numbers");
  num_vertices_ = counts[0];
  num_faces_ = counts[1];
  if (num_vertices_ > std::min(options_.max_vertices, kInt32Max))
    return resourceExhausted(name_ + ":" + std::to_string(cursor_.line()) + ": the file declares " +
                             std::to_string(num_vertices_) + " vertices, more than the limit of " +
                             std::to_string(std::min(options_.max_vertices, kInt32Max)) +
                             " (MeshReadOptions::max_vertices)");
  if (num_faces_ > std::min(options_.max_faces, kInt32Max))
    return resourceExhausted(name_ + ":" + std::to_string(cursor_.line()) + ": the file declares " +
                             std::to_string(num_faces_) + " faces, more than the limit of " +
                             std::to_string(std::min(options_.max_faces, kInt32Max)) + " (MeshReadOptions::max_faces)");
  if (num_vertices_ == 0) return error("the file declares 0 vertices");
  if (num_faces_ == 0) return error("the file declares 0 faces");
  return Status::ok();
}

Status OffParser::parseVertex(const char* p, const char* end, double* xyz) {
  for (int i = 0; i < 3; ++i) {
    p = skipBlanks(p, end);
    if (p == end) return error("vertex needs 3 coordinates, found " + std::to_string(i));
    const char* te = skipToken(p, end);
    const std::string_view token(p, static_cast<size_t>(te - p));
    if (!parseDouble(token, &xyz[i])) return error("vertex coordinate " + quoted(token) + " is not a number");
    if (!std::isfinite(xyz[i])) return error("vertex coordinate " + quoted(token) + " is not a finite number");
    p = te;
  }
  return Status::ok();
}

Status OffParser::parseFace(const char* p, const char* end) {
  p = skipBlanks(p, end);
  const char* te = skipToken(p, end);
  int64_t n = 0;
  if (!parseInt64(std::string_view(p, static_cast<size_t>(te - p)), &n))
    return error("face vertex count " + quoted(std::string_view(p, static_cast<size_t>(te - p))) +
                 " is not an integer");
  if (n < 3) return error("face needs at least 3 vertices, found " + std::to_string(n));
  if (n > options_.max_polygon_corners)
    return resourceExhausted(name_ + ":" + std::to_string(cursor_.line()) + ": face has " + std::to_string(n) +
                             " vertices, more than the limit of " + std::to_string(options_.max_polygon_corners) +
                             " (MeshReadOptions::max_polygon_corners)");
  polygon_.clear();
  p = te;
  for (int64_t k = 0; k < n; ++k) {
    p = skipBlanks(p, end);
    if (p == end) return error("face declares " + std::to_string(n) + " vertices but lists " + std::to_string(k));
    te = skipToken(p, end);
    const std::string_view token(p, static_cast<size_t>(te - p));
    int64_t index = 0;
    if (!parseInt64(token, &index)) return error("face vertex index " + quoted(token) + " is not an integer");
    if (index < 0 || index >= num_vertices_)
      return error("face vertex index " + std::to_string(index) + " out of range (the file has " +
                   std::to_string(num_vertices_) + " vertices)");
    polygon_.push_back(static_cast<int32_t>(index));
    p = te;
  }
  if (static_cast<int64_t>(faces_.size() / 3) + n - 2 > std::min(options_.max_faces, kInt32Max))
    return resourceExhausted(name_ + ":" + std::to_string(cursor_.line()) + ": more than " +
                             std::to_string(std::min(options_.max_faces, kInt32Max)) +
                             " triangles (MeshReadOptions::max_faces)");
  if (n == 3) {
    faces_.insert(faces_.end(), polygon_.begin(), polygon_.end());
    source_face_.push_back(face_);
    return Status::ok();
  }
  polygon_points_.clear();
  for (int32_t v : polygon_) {
    const double* x = &positions_[3 * static_cast<size_t>(v)];
    polygon_points_.emplace_back(x[0], x[1], x[2]);
  }
  polygon_triangles_.clear();
  const Status s = triangulatePolygon(polygon_points_, &polygon_triangles_);
  if (!s) return error("face: " + s.message());
  for (const auto& t : polygon_triangles_) {
    for (int32_t k : t) faces_.push_back(polygon_[static_cast<size_t>(k)]);
    source_face_.push_back(face_);
  }
  all_triangles_ = false;
  return Status::ok();
}

Expected<Mesh> OffParser::parse() {
  const char *p, *end;
  if (!cursor_.next(&p, &end)) return parseError(name_ + ": empty file (no OFF header)");
  FLEXI_RETURN_IF_ERROR(parseHeader(&p, end));
  if (p == end && !cursor_.next(&p, &end)) return error("the file ends before the element counts");
  FLEXI_RETURN_IF_ERROR(parseCounts(p, end));

  // Every vertex line takes at least 6 bytes ("0 0 0\n"), every face line 8: no reserving more.
  positions_.reserve(3 * static_cast<size_t>(std::min<int64_t>(num_vertices_, cursor_.remainingBytes() / 6)));
  for (int64_t v = 0; v < num_vertices_; ++v) {
    if (!cursor_.next(&p, &end))
      return error("the file ends after " + std::to_string(v) + " of " + std::to_string(num_vertices_) + " vertices");
    double xyz[3];
    FLEXI_RETURN_IF_ERROR(parseVertex(p, end, xyz));
    positions_.insert(positions_.end(), xyz, xyz + 3);
  }
  faces_.reserve(3 * static_cast<size_t>(std::min<int64_t>(num_faces_, cursor_.remainingBytes() / 8)));
  for (; face_ < num_faces_; ++face_) {
    if (!cursor_.next(&p, &end))
      return error("the file ends after " + std::to_string(face_) + " of " + std::to_string(num_faces_) + " faces");
    FLEXI_RETURN_IF_ERROR(parseFace(p, end));
  }

  Mesh mesh;
  mesh.positions = Eigen::Map<const Positions>(positions_.data(), static_cast<Eigen::Index>(num_vertices_), 3);
  const Eigen::Index num_triangles = static_cast<Eigen::Index>(faces_.size() / 3);
  mesh.faces = Eigen::Map<const Triangles>(faces_.data(), num_triangles, 3);
  if (!all_triangles_) mesh.source_face = Eigen::Map<const Eigen::VectorXi>(source_face_.data(), num_triangles);
  return mesh;
}

}  // namespace

Expected<Mesh> readOffFromMemory(std::string_view text, std::string_view name, const MeshReadOptions& options) {
  return OffParser(text, name, options).parse();
}

}  // namespace flexi
