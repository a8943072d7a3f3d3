#pragma once
// The input rules every SessionStore implementation applies before touching its storage, in one
// place so that the backends refuse exactly the same inputs with the same codes and messages (see
// session_store.h, "Errors" and "Ids"). These are the SQLite store's rules as it shipped them
// (server/store/sqlite_store.cpp, anonymous namespace), unchanged; the PostgreSQL store uses these.

#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <string_view>

#include "core/common/status.h"
#include "server/store/session_store.h"
#include "server/store/sha256.h"

namespace flexi::server::store_rules {

/// Longest media type putAsset accepts, in bytes.
inline constexpr std::size_t kMaxMediaTypeBytes = 255;
/// Largest revision (expected or compacted) accepted: revisions are stored as signed 64-bit
/// integers by both backends.
inline constexpr std::uint64_t kMaxRevision = static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max());

/// `s` in single quotes, for messages ("no session 'abc'").
inline std::string quoteId(std::string_view s) {
  // Appended piecewise: `"'" + std::string(s)` trips GCC 12's false -Wrestrict positive.
  std::string out;
  out.reserve(s.size() + 2);
  out.push_back('\'');
  out.append(s);
  out.push_back('\'');
  return out;
}

/// Session ids: any non-empty string of at most kMaxSessionIdBytes bytes.
inline Status checkSessionId(const std::string& id) {
  if (id.empty()) return invalidArgument("empty session id");
  if (id.size() > kMaxSessionIdBytes)
    return invalidArgument("session id of " + std::to_string(id.size()) + " bytes (at most " +
                           std::to_string(kMaxSessionIdBytes) + ")");
  return Status::ok();
}

/// Asset ids: exactly 64 lowercase hex digits.
inline Status checkAssetId(const std::string& id) {
  if (!isSha256Hex(id)) return invalidArgument("malformed asset id " + quoteId(id) + " (64 lowercase hex digits)");
  return Status::ok();
}

/// meta_json / edit_json / state_json of at most `limit` bytes (`what` names the argument).
inline Status checkJsonSize(std::string_view json, std::size_t limit, std::string_view what) {
  if (json.size() > limit)
    return resourceExhausted(std::string(what) + " of " + std::to_string(json.size()) +
                             " bytes exceeds max_json_bytes (" + std::to_string(limit) + ")");
  return Status::ok();
}

/// putAsset's arguments: a non-empty media type of at most kMaxMediaTypeBytes, at most
/// `max_asset_bytes` of content.
inline Status checkPutAsset(std::string_view bytes, std::string_view media_type, std::size_t max_asset_bytes) {
  if (media_type.empty()) return invalidArgument("putAsset: empty media type");
  if (media_type.size() > kMaxMediaTypeBytes)
    return invalidArgument("putAsset: media type longer than " + std::to_string(kMaxMediaTypeBytes) + " bytes");
  if (bytes.size() > max_asset_bytes)
    return resourceExhausted("asset of " + std::to_string(bytes.size()) + " bytes exceeds max_asset_bytes (" +
                             std::to_string(max_asset_bytes) + ")");
  return Status::ok();
}

}  // namespace flexi::server::store_rules
