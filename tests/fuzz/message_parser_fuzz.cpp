// Fuzz target for everything the server parses from clients (issue 4: "a libFuzzer target for the
// message parser"): one input is tried as a WebSocket/REST edit message (JSON → applyEdit on a
// session with stickers and constraints, and as a stored session state), as a stored history
// snapshot, as a constraint set, and as a multipart/form-data body. Nothing may crash, hang, leak or trip a sanitizer; errors are
// fine. Invariants checked: an edit that decodes encodes to its journal form and decodes back to
// the same edit (and the same text); an edit that is accepted gives a state that round-trips
// through JSON.
//
// With clang: cmake -DFLEXI_BUILD_FUZZ=ON -DCMAKE_CXX_COMPILER=clang++ builds `message_parser_fuzzer`
// (libFuzzer + ASan/UBSan): build/tests/message_parser_fuzzer protocol/examples -max_total_time=60.
// Any compiler: `message_parser_fuzz_smoke` runs the same target over the golden examples and
// random mutations of them for a bounded time (a ctest test).

#include <nlohmann/json.hpp>

#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "core/common/json_parse.h"
#include "core/io/mesh_reader.h"
#include "protocol/constraints_json.h"
#include "protocol/edit_json.h"
#include "server/app/multipart.h"
#include "server/app/session_state.h"
#include "server/app/session_state_json.h"

namespace {

using namespace flexi;
using namespace flexi::server;

const SessionState& seededState() {
  static const SessionState s = [] {
    SessionState st;
    const MeshSize mesh{1000, 2000};
    for (int k = 0; k < 2; ++k) {
      auto r = applyEdit(st, {{"op", "add_sticker"}, {"image", "img"}}, mesh);
      st = r->state;
      for (int c = 0; c < 4; ++c)
        st = applyEdit(st,
                       {{"op", "add_constraint"}, {"sticker", r->created}, {"mesh", {{"vertex", 10 * c}}}, {"image", {c, c}}},
                       mesh)
                 ->state;
    }
    return st;
  }();
  return s;
}

void check(bool ok) {
  if (!ok) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view in(reinterpret_cast<const char*>(data), size);
  // As the server parses every message: depth-limited (a deep document is refused here, before
  // anything could recurse on it).
  const auto parsed = parseJson(in);
  if (parsed) {
    const nlohmann::json& j = *parsed;
    if (auto e = protocol::editFromJson(j)) {
      const nlohmann::json journal = protocol::toJson(*e);
      auto back = protocol::editFromJson(journal);
      check(back.hasValue() && *back == *e && protocol::toJson(*back).dump() == journal.dump());
    }
    auto r = applyEdit(seededState(), j, {1000, 2000}, {4, 8});
    if (r) {
      auto back = sessionStateFromJson(nlohmann::json::parse(toJson(r->state).dump()));
      check(back.hasValue() && toJson(*back) == toJson(r->state));
    }
    (void)sessionStateFromJson(j);
    (void)protocol::constraintSetFromJson(j);
  }
  // As a stored history snapshot (bounded journals: what a reload reads back from the store; seed
  // tests/fuzz/seeds/json/history_snapshot.json, written by a real server). One that is accepted
  // must write itself back exactly.
  if (auto h = historyFromSnapshotJson(in, 16)) {
    const std::string text = toSnapshotJson(*h).dump();
    auto again = historyFromSnapshotJson(text, 16);
    check(again.hasValue() && toSnapshotJson(*again).dump() == text);
  }
  (void)protocol::parseConstraintSet(in);
  (void)parseMultipart(in, "B", 16);
  if (size > 0) (void)multipartBoundary(in);
  // Small limits keep each run fast; a file declaring more must be refused before it costs
  // memory (seeds in tests/fuzz/seeds/mesh: lying glTF accessor counts, ...).
  MeshReadOptions limits;
  limits.max_faces = 20000;
  limits.max_vertices = 60000;
  (void)readMeshFromMemory(in, "", limits);
  (void)readMeshFromMemory(in, "fuzz.obj", limits);
  return 0;
}
