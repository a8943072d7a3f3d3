#pragma once
// A deterministic edit script for the reload and crash tests of bounded journals (issue 16), on
// the 10 x 10 vertex grid (kGridMesh, gridObj()): two stickers, six constraints on vertices and in
// faces, then cycles of a drag gesture (one undo step), undo/redo runs (some refused: nothing to
// redo), a move in the mesh whose barycentric coordinates the parser renormalizes, a rename, and a
// repeat of an earlier request id (answered, not applied, while remembered). Some edits carry
// request ids. Every edit depends only on its index, so a twin fed the same indices must end up
// exactly where the session did.

#include <cstddef>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "protocol/edit_json.h"
#include "server/app/session_state.h"

namespace flexi::server::test {

inline const MeshSize kGridMesh{100, 162};

/// The grid as an OBJ file (kGridMesh: 100 vertices, 162 faces).
inline std::string gridObj() {
  std::ostringstream obj;
  for (int y = 0; y < 10; ++y)
    for (int x = 0; x < 10; ++x) obj << "v " << x * 0.1 << ' ' << y * 0.1 << " 0\n";
  for (int y = 0; y < 9; ++y)
    for (int x = 0; x < 9; ++x) {
      const int i = y * 10 + x + 1;  // OBJ indices start at 1
      obj << "f " << i << ' ' << i + 1 << ' ' << i + 11 << "\nf " << i << ' ' << i + 11 << ' ' << i + 10 << '\n';
    }
  return obj.str();
}

/// prefix + n, appended: `"k" + std::to_string(n)` trips GCC 12's false -Wrestrict positive.
inline std::string tag(const char* prefix, std::size_t n) {
  std::string s(prefix);
  s += std::to_string(n);
  return s;
}

/// Decodes an edit as the server does where it arrives (protocol::editFromJson), then prepares it
/// on `h`: the decoding's errors and the history's, as a session answers.
inline Expected<PreparedEdit> prepare(const EditHistory& h, const nlohmann::json& edit, const MeshSize& mesh) {
  FLEXI_ASSIGN_OR_RETURN(const protocol::Edit decoded, protocol::editFromJson(edit));
  return h.prepare(decoded, mesh);
}

/// Edit number k of the script.
inline nlohmann::json scriptEdit(std::size_t k) {
  using nlohmann::json;
  if (k == 0) return {{"op", "add_sticker"}, {"image", "photo-a"}, {"request", "k0"}};
  if (k == 1) return {{"op", "add_sticker"}, {"image", "photo-b"}, {"name", "back"}, {"mode", "similarity"},
                      {"request", "k1"}};
  if (k < 8) {  // c3 .. c8: s1 gets c3, c5, c7; s2 gets c4, c6, c8
    json e = {{"op", "add_constraint"}, {"sticker", k % 2 == 0 ? "s1" : "s2"}, {"image", {k * 13.25, k * 7.5}},
              {"request", tag("k", k)}};
    if (k % 3 == 0)
      e["mesh"] = {{"face", (k * 11) % 162}, {"bary", {0.2, 0.3, 0.5}}};
    else
      e["mesh"] = {{"vertex", (k * 7) % 100}};
    return e;
  }
  const std::size_t j = k - 8, cycle = j / 16, p = j % 16;
  const std::size_t which = cycle % 6;  // c3 .. c8
  const std::string sticker = which % 2 == 0 ? "s1" : "s2", constraint = tag("c", 3 + which);
  if (p <= 8) {
    json e = {{"op", "move_constraint"},
              {"sticker", sticker},
              {"constraint", constraint},
              {"image", {(100.0 + p * 1.37 + cycle * 0.001) / 3.0, 50.0 + p * 2.11 - cycle / 7.0}},
              {"drag", tag("g", cycle)}};
    if (p == 0) e["request"] = tag("d", cycle);
    return e;
  }
  if (p == 9) return {{"op", "undo"}, {"request", tag("u", cycle)}};
  if (p == 10) return {{"op", "undo"}};
  if (p <= 13) return {{"op", "redo"}};
  if (p == 14) {
    if (cycle % 7 == 3) return {{"op", "update_sticker"}, {"sticker", "s2"}, {"name", tag("back ", cycle)}};
    return {{"op", "move_constraint"},
            {"sticker", sticker},
            {"constraint", constraint},
            {"mesh", {{"face", (cycle * 5) % 162}, {"bary", {1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0}}}}};
  }
  // A resend of an earlier request: answered with its first answer while it is remembered.
  return {{"op", "undo"}, {"request", tag("k", cycle % 8)}};
}

}  // namespace flexi::server::test
