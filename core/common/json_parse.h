#pragma once
// Parsing JSON that comes from outside (requests, WebSocket messages, uploaded glTF, constraint
// files) with limits that make hostile documents harmless.
//
// Why not nlohmann::json::parse: the parser itself is iterative, but what happens to the parsed
// value is not: destroying, copying, comparing or dumping a json tree recurses once per nesting
// level, so a 420 KB body of 70,000 nested objects overflows the stack in whatever touches it
// next. Here the document is built through nlohmann's SAX interface and parsing stops at the first
// value nested deeper than JsonParseOptions::max_depth, before any deep tree exists. Duplicate
// object keys (which nlohmann silently resolves to the last one, so two readers of the same text
// can disagree on what it says) are refused too.

#include <cstddef>
#include <nlohmann/json.hpp>
#include <string_view>

#include "core/common/status.h"

namespace flexi {

struct JsonParseOptions {
  /// Deepest nesting of arrays and objects accepted: the document's top-level value is at depth 1
  /// (so `{"a": [1]}` has depth 2). Our own formats need at most 6; glTF a little more.
  int max_depth = 64;
  /// Refuse an object that has the same key twice (the message names the key).
  bool reject_duplicate_keys = true;
};

/// The JSON value in `text` (one value, surrounding white space allowed). kParseError with a
/// message saying what and where: "not valid JSON at byte 17: ...", "JSON nested deeper than 64
/// levels", "duplicate key \"op\" in a JSON object". Thread-safe.
Expected<nlohmann::json> parseJson(std::string_view text, const JsonParseOptions& options = {});

}  // namespace flexi
