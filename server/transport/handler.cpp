#include "server/transport/handler.h"

#include <algorithm>

namespace flexi::server {

Response makeTextResponse(const Request& req, http::status status, std::string body,
                          std::string_view content_type) {
  Response res{status, req.version()};
  res.set(http::field::content_type, boost::beast::string_view(content_type.data(), content_type.size()));
  res.keep_alive(req.keep_alive());
  res.body() = std::move(body);
  res.prepare_payload();
  return res;
}

std::vector<std::string> offeredSubprotocols(const Request& upgrade) {
  std::vector<std::string> out;
  // The header may be repeated; each value is a comma-separated token list.
  for (const auto& field : upgrade) {
    if (field.name() != http::field::sec_websocket_protocol) continue;
    std::string_view v(field.value().data(), field.value().size());
    while (!v.empty()) {
      const std::size_t comma = v.find(',');
      std::string_view token = v.substr(0, comma);
      v = comma == std::string_view::npos ? std::string_view{} : v.substr(comma + 1);
      while (!token.empty() && (token.front() == ' ' || token.front() == '\t')) token.remove_prefix(1);
      while (!token.empty() && (token.back() == ' ' || token.back() == '\t')) token.remove_suffix(1);
      if (!token.empty()) out.emplace_back(token);
    }
  }
  return out;
}

UpgradeDecision negotiateSubprotocol(const Request& upgrade, std::string_view wanted, bool required) {
  const std::vector<std::string> offered = offeredSubprotocols(upgrade);
  if (std::find(offered.begin(), offered.end(), wanted) != offered.end())
    return UpgradeDecision::accept(std::string(wanted));
  if (offered.empty() && !required) return UpgradeDecision::accept();
  return UpgradeDecision::reject(http::status::bad_request,
                                 "unsupported WebSocket subprotocol; this server speaks " + std::string(wanted) + "\n");
}

}  // namespace flexi::server
