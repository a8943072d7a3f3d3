#include "server/app/http_util.h"

#include <algorithm>
#include <cctype>

#include "core/common/json_parse.h"

namespace flexi::server {

namespace {

bool iequals(std::string_view a, std::string_view b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
           return std::tolower(static_cast<unsigned char>(x)) == std::tolower(static_cast<unsigned char>(y));
         });
}

// The token is a secret; its length is not.
bool constantTimeEquals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

}  // namespace

http::status httpStatus(StatusCode code) {
  switch (code) {
    case StatusCode::kOk:
      return http::status::ok;
    case StatusCode::kParseError:
      return http::status::bad_request;
    case StatusCode::kInvalidArgument:
      return http::status::unprocessable_entity;
    case StatusCode::kNotFound:
      return http::status::not_found;
    case StatusCode::kFailedPrecondition:
      return http::status::conflict;
    case StatusCode::kResourceExhausted:
      return http::status::payload_too_large;
    case StatusCode::kUnimplemented:
      return http::status::not_implemented;
    case StatusCode::kIoError:
      return http::status::internal_server_error;
    case StatusCode::kStorageFull:
      return http::status::insufficient_storage;
    case StatusCode::kUnavailable:
      return http::status::service_unavailable;
  }
  return http::status::internal_server_error;
}

Response problemResponse(const Request& req, http::status code, const std::string& detail) {
  const nlohmann::json body = {{"type", "about:blank"},
                               {"title", std::string(http::obsolete_reason(code))},
                               {"status", static_cast<int>(code)},
                               {"detail", detail}};
  return makeTextResponse(req, code, body.dump(), "application/problem+json");
}

Response problemResponse(const Request& req, const Status& status) {
  if (isLeaseRefusal(status)) {
    // Owned by another node (session_store.h "Ownership"): no redirect (the client cannot reach a
    // node by name behind the balancer), a retry that the balancer routes to the owner.
    const nlohmann::json body = {{"type", kProblemOwnedByAnotherNode},
                                 {"title", "Session owned by another node"},
                                 {"status", 503},
                                 {"detail", status.message()}};
    Response r = makeTextResponse(req, http::status::service_unavailable, body.dump(), "application/problem+json");
    r.set(http::field::retry_after, "1");
    return r;
  }
  Response r = problemResponse(req, httpStatus(status.code()), status.message());
  if (status.code() == StatusCode::kUnavailable) r.set(http::field::retry_after, "5");  // it is for now
  return r;
}

Response jsonResponse(const Request& req, http::status status, const nlohmann::json& body) {
  return makeTextResponse(req, status, body.dump(), "application/json");
}

Response binaryResponse(const Request& req, std::string body, std::string_view type) {
  return makeTextResponse(req, http::status::ok, std::move(body), type);
}

std::vector<std::string> splitPath(std::string_view target) {
  std::string_view path = target.substr(0, target.find('?'));
  std::vector<std::string> parts;
  size_t start = 1;
  while (start <= path.size()) {
    const size_t end = path.find('/', start);
    const std::string_view part =
        path.substr(start, end == std::string_view::npos ? std::string_view::npos : end - start);
    if (!part.empty()) parts.emplace_back(part);
    if (end == std::string_view::npos) break;
    start = end + 1;
  }
  return parts;
}

std::string queryParam(std::string_view target, const std::string& name) {
  const size_t q = target.find('?');
  if (q == std::string_view::npos) return {};
  std::string_view query = target.substr(q + 1);
  while (!query.empty()) {
    const size_t amp = query.find('&');
    const std::string_view kv = query.substr(0, amp);
    const size_t eq = kv.find('=');
    if (kv.substr(0, eq) == name) return std::string(eq == std::string_view::npos ? "" : kv.substr(eq + 1));
    if (amp == std::string_view::npos) break;
    query = query.substr(amp + 1);
  }
  return {};
}

bool bearerTokenMatches(std::string_view header, std::string_view token) {
  const size_t space = header.find(' ');
  if (space == std::string_view::npos || !iequals(header.substr(0, space), "bearer")) return false;
  std::string_view credentials = header.substr(space);
  while (!credentials.empty() && credentials.front() == ' ') credentials.remove_prefix(1);
  return constantTimeEquals(credentials, token);
}

bool upgradeCarriesToken(const Request& upgrade, std::string_view token) {
  return bearerTokenMatches(sv(upgrade[http::field::authorization]), token) ||
         constantTimeEquals(queryParam(sv(upgrade.target()), "access_token"), token);
}

Expected<nlohmann::json> parseJsonBody(const Request& req) {
  auto body = parseJson(req.body());
  if (!body) {
    const std::string& why = body.status().message();  // "not valid JSON at byte ...", or depth / duplicate key
    return parseError(why.starts_with("not valid JSON") ? "the request body is " + why
                                                        : "the request body is refused: " + why);
  }
  if (!body->is_object()) return parseError("the request body must be a JSON object");
  return body;
}

}  // namespace flexi::server
