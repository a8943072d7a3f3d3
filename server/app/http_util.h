#pragma once
// The small HTTP pieces every route of the application shares (server/app/api.cpp, the WebSocket
// upgrade in session_socket.cpp, the one-shot route in texture_route.cpp): status mapping, JSON and
// problem responses, path and query parsing, the bearer-token check, request bodies as bounded
// JSON. No state.

#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/status.h"
#include "server/store/session_store.h"
#include "server/transport/handler.h"

namespace flexi::server {

/// The HTTP status of a Status code (protocol/README.md "Errors"): parse error 400, invalid
/// argument 422, not found 404, failed precondition 409, resource exhausted 413, unimplemented
/// 501, I/O error 500, storage full 507, unavailable 503 (with Retry-After in problemResponse).
http::status httpStatus(StatusCode code);

/// The problem type of a request for a session that another node of a scale-out deployment owns
/// (or that this node just lost): 503 with Retry-After, retry (the balancer routes to the owner).
inline constexpr const char* kProblemOwnedByAnotherNode = "urn:flexistickers:problem:session-owned-by-another-node";

/// An RFC 9457 problem (application/problem+json) with `detail`; or the Status's message at its
/// status (a lease refusal, isLeaseRefusal: 503 of type kProblemOwnedByAnotherNode, Retry-After 1).
Response problemResponse(const Request& req, http::status code, const std::string& detail);
Response problemResponse(const Request& req, const Status& status);
Response jsonResponse(const Request& req, http::status status, const nlohmann::json& body);
Response binaryResponse(const Request& req, std::string body, std::string_view type);

inline std::string_view sv(boost::beast::string_view s) { return {s.data(), s.size()}; }

/// The non-empty segments of a request target's path ("/v1/sessions/x?y" → {"v1", "sessions", "x"}).
std::vector<std::string> splitPath(std::string_view target);
/// The raw value of query parameter `name` ("" when absent).
std::string queryParam(std::string_view target, const std::string& name);

/// `Authorization: Bearer TOKEN` (the scheme in any case, RFC 9110 §11.1), compared in time
/// independent of where it differs.
bool bearerTokenMatches(std::string_view authorization, std::string_view token);
/// The token as the WebSocket upgrade may carry it: that header, or ?access_token= (RFC 6750 §2.3;
/// browsers cannot set headers on a WebSocket).
bool upgradeCarriesToken(const Request& upgrade, std::string_view token);

/// The body as a JSON object: depth-limited and without duplicate keys (core/common/json_parse.h),
/// else kParseError saying why.
Expected<nlohmann::json> parseJsonBody(const Request& req);

}  // namespace flexi::server
