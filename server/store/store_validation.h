#pragma once
// The input rules every SessionStore implementation applies before touching its storage, in one
// place so that the backends refuse exactly the same inputs with the same codes and messages (see
// session_store.h, "Errors" and "Ids"). These are the SQLite store's rules as it shipped them
// (server/store/sqlite_store.cpp, anonymous namespace), unchanged; the PostgreSQL store uses these.

#include <chrono>
#include <cstddef>
#include <ctime>
#include <optional>
#include <cstdint>
#include <cstdio>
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

/// claimLease's node id and every lease's ttl.
inline Status checkLeaseArgs(const std::string& node_id, std::chrono::milliseconds ttl) {
  if (node_id.empty()) return invalidArgument("empty node id");
  if (node_id.size() > kMaxNodeIdBytes)
    return invalidArgument("node id of " + std::to_string(node_id.size()) + " bytes (at most " +
                           std::to_string(kMaxNodeIdBytes) + ")");
  if (ttl.count() <= 0) return invalidArgument("lease ttl of " + std::to_string(ttl.count()) + " ms (must be > 0)");
  // Both backends add it to a timestamp in ms; a year is more than any deployment wants.
  if (ttl > std::chrono::hours(24 * 366)) return invalidArgument("lease ttl longer than a year");
  return Status::ok();
}
inline Status checkFence(const LeaseFence& fence) {
  if (fence.epoch == 0) return Status::ok();
  if (fence.owner.empty() || fence.owner.size() > kMaxNodeIdBytes) return invalidArgument("fence with a malformed node id");
  if (fence.epoch >= kMaxRevision) return invalidArgument("fence epoch out of range");
  return Status::ok();
}

/// `unix_ms` as an RFC 3339 UTC time with milliseconds ("2026-12-24T00:01:02.345Z").
inline std::string isoTimeMs(std::int64_t unix_ms) {
  const std::time_t secs = static_cast<std::time_t>(unix_ms / 1000);
  std::tm tm{};
  gmtime_r(&secs, &tm);
  char buf[80];  // room for any int the compiler can imagine (-Wformat-truncation)
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday,
                tm.tm_hour, tm.tm_min, tm.tm_sec, static_cast<int>(unix_ms % 1000));
  return buf;
}

/// Whether the stored lease `current` is the one `fence` names (same owner and epoch), expired or not.
inline bool isLeaseOf(const std::optional<SessionLease>& current, const LeaseFence& fence) {
  return current && current->owner == fence.owner && current->epoch == fence.epoch;
}

/// The lease refusal (session_store.h "Ownership") for a write or renewal under `fence` (epoch 0:
/// unfenced; a claim passes LeaseFence{}) that found `current` (nullopt: never claimed) at the
/// store's time `now_ms`.
inline Status leaseRefusal(const std::string& session_id, const LeaseFence& fence,
                           const std::optional<SessionLease>& current, std::int64_t now_ms) {
  std::string msg(kLeaseRefusedPrefix);
  msg += "session " + quoteId(session_id);
  const bool held = current && current->expires_ms > now_ms;
  if (held && (fence.epoch == 0 || !isLeaseOf(current, fence))) {
    msg += " is owned by another node (" + quoteId(current->owner) + ", epoch " + std::to_string(current->epoch) +
           ") until " + isoTimeMs(current->expires_ms);
  } else if (isLeaseOf(current, fence)) {
    msg += ": the lease of node " + quoteId(fence.owner) + " (epoch " + std::to_string(fence.epoch) + ") expired at " +
           isoTimeMs(current->expires_ms);
  } else if (current) {
    msg += ": the lease of node " + quoteId(fence.owner) + " (epoch " + std::to_string(fence.epoch) +
           ") was lost; the last lease (" + quoteId(current->owner) + ", epoch " + std::to_string(current->epoch) +
           ") expired at " + isoTimeMs(current->expires_ms);
  } else {
    msg += ": no node holds a lease on it (epoch " + std::to_string(fence.epoch) + " was never granted)";
  }
  if (fence.epoch != 0) msg += "; this node's lease (epoch " + std::to_string(fence.epoch) + ") is not current";
  return failedPrecondition(std::move(msg));
}

/// Whether a write under `fence` may go ahead given the stored lease `current` at `now_ms`.
inline bool fenceAdmits(const LeaseFence& fence, const std::optional<SessionLease>& current, std::int64_t now_ms) {
  if (fence.epoch == 0) return !current || current->expires_ms <= now_ms;
  return isLeaseOf(current, fence) && current->expires_ms > now_ms;
}

}  // namespace flexi::server::store_rules
