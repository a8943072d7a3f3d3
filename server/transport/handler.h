#pragma once
// The application interface of the transport: what the server calls, and the connection handle it
// gives back. The transport knows nothing of the application; the application knows nothing of
// sockets, strands or Beast streams beyond the HTTP message types below.
//
// Threading model (the contract):
//  - Every handler (HttpHandler, every WebSocketHandler method) is called on a thread of the
//    server's WORKER POOL, never on an I/O thread, so handlers may compute, block on a store or
//    sleep without stalling other connections. Several handlers run at once (one per worker).
//  - For one WebSocket connection the calls are serial and ordered: onOpen, then onMessage in
//    arrival order, each one returning before the next starts, then onClose exactly once.
//    Different connections run in parallel.
//  - A handler that throws: HTTP -> the client gets 500 and the server carries on; WebSocket ->
//    that connection is closed with 1011 (internal error), the others are untouched.

#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/http.hpp>

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <utility>
#include <variant>
#include <vector>

namespace flexi::server {

namespace http = boost::beast::http;
using tcp = boost::asio::ip::tcp;

/// An HTTP request with its whole body in memory (bounded by ServerOptions::max_body_bytes).
using Request = http::request<http::string_body>;
/// An in-memory response. Content-Length is set by the transport (prepare_payload) unless the
/// handler set Content-Length or Transfer-Encoding itself (a HEAD response sets it, body empty).
using Response = http::response<http::string_body>;
/// A response streamed from a file (static files, large downloads).
using FileResponse = http::response<http::file_body>;
/// What an HTTP handler returns: either kind; a Response converts implicitly.
using HttpResponse = std::variant<Response, FileResponse>;

/// request -> response. Called on a worker thread (see above); the request is the handler's to
/// keep (moved in). Keep-alive is decided by the transport from the request (and by stop()).
/// Plain function so the application's routing is testable without sockets.
using HttpHandler = std::function<HttpResponse(Request)>;

/// A small text response with Content-Type, version and keep-alive copied from `req`.
Response makeTextResponse(const Request& req, http::status status, std::string body,
                          std::string_view content_type = "text/plain; charset=utf-8");

/// The application's handle on one open WebSocket. Cheap to copy around (shared_ptr); holding it
/// does not keep the socket open. Every member is thread-safe and may be called from any thread.
class Connection {
 public:
  virtual ~Connection() = default;

  /// Queues one message (text or binary) behind those already queued; returns at once. Dropped
  /// silently when the connection is closing or closed. When the outbound queue would exceed
  /// ServerOptions::ws_max_queue_messages / ws_max_queue_bytes the client is too slow: the queue is
  /// discarded and the connection closed with 1008 "client is too slow".
  virtual void send(std::string payload, bool binary = false) = 0;
  /// One message of sendLatest: payload and whether it is binary.
  using Message = std::pair<std::string, bool>;
  /// send() for a group of messages of which only the newest group matters (the latest atlas
  /// frame and its summary): when the last group queued with the same `slot` (1..255) is still
  /// wholly queued (none of it being written), these take its place in the queue instead of
  /// queuing behind it; otherwise they are queued as send() would. A client that reads slower
  /// than frames are painted so gets the newest frame at its own pace, never a backlog of old
  /// ones, and the messages of a group always arrive together, in order. This default (a
  /// connection without a queue of its own) sends them.
  virtual void sendLatest(std::vector<Message> messages, std::uint8_t slot) {
    (void)slot;
    for (Message& m : messages) send(std::move(m.first), m.second);
  }
  /// Sends what is already queued, then a close frame with `code` (RFC 6455 status) and `reason`
  /// (at most 123 bytes; longer is cut). Idempotent: the first close wins.
  virtual void close(std::uint16_t code, std::string reason) = 0;
  /// Process-unique, never reused, > 0.
  virtual std::uint64_t id() const = 0;
  /// Peer address as seen by the server (no proxy headers interpreted).
  virtual const tcp::endpoint& remoteEndpoint() const = 0;
  /// The upgrade request (method, target with query, headers; empty body), e.g. to read a session
  /// id from the URL.
  virtual const Request& upgradeRequest() const = 0;
  /// The negotiated subprotocol (empty when none).
  virtual const std::string& subprotocol() const = 0;
  /// False once the transport has begun closing or has closed the connection.
  virtual bool isOpen() const = 0;
};

/// How a WebSocket connection ended.
struct CloseInfo {
  std::uint16_t code = 1006;  ///< RFC 6455 close code; 1006 (abnormal) when no close frame was exchanged
  std::string reason;         ///< the close frame's reason text, if any
  bool by_peer = false;       ///< true when the client sent the close frame first
  std::string error;          ///< transport error when abnormal (reset, timeout, ...), else empty
};

/// The answer to an upgrade request (see WebSocketHandler::onUpgrade).
struct UpgradeDecision {
  http::status status = http::status::switching_protocols;  ///< switching_protocols = accept
  std::string subprotocol;  ///< accept only: echoed in Sec-WebSocket-Protocol; must be one the client offered
  std::string body;         ///< reject only: response text (a short reason)

  bool accepted() const { return status == http::status::switching_protocols; }
  static UpgradeDecision accept(std::string subprotocol = {}) {
    return {http::status::switching_protocols, std::move(subprotocol), {}};
  }
  static UpgradeDecision reject(http::status status, std::string body) { return {status, {}, std::move(body)}; }
};

/// The subprotocols the client offered in Sec-WebSocket-Protocol, in its order (trimmed).
std::vector<std::string> offeredSubprotocols(const Request& upgrade);

/// The subprotocol policy FlexiStickers uses (`flexistickers.v1`), for onUpgrade:
///  - the client offers `wanted` (among others or alone) -> accept, echoing `wanted`;
///  - the client offers subprotocols but not `wanted` -> reject with 400 before the upgrade (an
///    HTTP answer is clearer than an accepted-then-closed socket; browsers then fail the connect);
///  - the client offers none -> accept without a subprotocol when `required` is false, else 400.
UpgradeDecision negotiateSubprotocol(const Request& upgrade, std::string_view wanted, bool required = false);

/// The WebSocket half of the application. Every method runs on the worker pool (see the top).
class WebSocketHandler {
 public:
  virtual ~WebSocketHandler() = default;

  /// Decides an upgrade request whose Origin already passed ServerOptions::allowed_origins: accept
  /// (with the subprotocol to echo) or reject with an HTTP status (404 unknown path, 403, 400...).
  /// Default: accept with no subprotocol.
  virtual UpgradeDecision onUpgrade(const Request& upgrade) { return UpgradeDecision::accept(); }
  /// The handshake completed; `conn` may be stored and used from any thread.
  virtual void onOpen(const std::shared_ptr<Connection>& conn) {}
  /// One complete message (text when !binary), at most ServerOptions::max_ws_message_bytes.
  virtual void onMessage(const std::shared_ptr<Connection>& conn, std::string payload, bool binary) = 0;
  /// A message was dropped by the per-connection rate limit (RateLimitAction::kDrop), in order with
  /// the other calls; e.g. send the client an error. Default: nothing.
  virtual void onRateLimited(const std::shared_ptr<Connection>& conn) {}
  /// Called once, after the last onMessage, for every connection that got onOpen (unless stop()
  /// had to abandon a connection whose I/O never finished; see Server::stop).
  virtual void onClose(const std::shared_ptr<Connection>& conn, const CloseInfo& info) {}
};

}  // namespace flexi::server
