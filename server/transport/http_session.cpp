// The HTTP side of a connection (server/transport/server.h for the contract): requests read with
// their limits and timeouts, handlers run on the worker pool, answers written in order, keep-alive,
// the WebSocket upgrade (handed to websocket_session.cpp) and the stop protocol.
#include "server/transport/server_impl.h"

namespace flexi::server::detail {
namespace {

// The liveness answer on a kept-alive HTTP/1.1 connection, exactly what makeTextResponse and
// onResponse would serialize for it (HEAD: the same header, no body).
constexpr std::string_view kLivenessAnswer =
    "HTTP/1.1 200 OK\r\n"
    "Content-Type: text/plain; charset=utf-8\r\n"
    "Content-Length: 3\r\n"
    "Cache-Control: no-store\r\n"
    "\r\n"
    "ok\n";
constexpr std::string_view kLivenessHeadAnswer = kLivenessAnswer.substr(0, kLivenessAnswer.size() - 3);


class HttpSession final : public SessionBase, public std::enable_shared_from_this<HttpSession> {
 public:
  /// `address` is the client address counted against max_connections_per_address (empty: not
  /// counted); `over_address_limit`: counting it would pass that limit (answer 429 at once).
  HttpSession(Server::Impl& server, tcp::socket&& socket, bool overloaded, std::string address,
              bool over_address_limit)
      : s_(server),
        slot_(server, std::move(address)),
        id_(server.next_id.fetch_add(1)),
        stream_(std::move(socket)),
        read_timer_(stream_.get_executor()),
        overloaded_(overloaded),
        over_address_limit_(over_address_limit) {
    error_code ec;
    remote_ = stream_.socket().remote_endpoint(ec);
  }
  ~HttpSession() override { s_.unregisterSession(id_); }

  void run() {
    if (s_.registerSession(id_, weak_from_this())) shutting_down_ = true;
    if (over_address_limit_) {
      // Without waiting for its request: the point is not to hold a slot for this address.
      net::dispatch(stream_.get_executor(), [self = shared_from_this()] {
        bump(self->s_.metrics.rejected_429);
        Response res = problem(11, http::status::too_many_requests, "too many connections from this address");
        res.set(http::field::retry_after, "1");
        self->sendFinal(std::move(res));
      });
      return;
    }
    net::dispatch(stream_.get_executor(), beast::bind_front_handler(&HttpSession::doRead, shared_from_this()));
  }

  void beginShutdown() override {
    net::post(stream_.get_executor(), [self = shared_from_this()] {
      self->shutting_down_ = true;
      // Idle between requests: close now. Mid-request or mid-handler: finish it, then close.
      if (self->reading_ && !self->receivedSome()) self->closeNow();
    });
  }
  void forceClose() override {
    net::post(stream_.get_executor(), [self = shared_from_this()] { self->closeNow(); });
  }

 private:
  bool receivedSome() const { return buffer_.size() > 0 || (parser_ && parser_->got_some()); }

  void doRead() {
    if (shutting_down_ || s_.isStopping()) {
      closeNow();
      return;
    }
    parser_.emplace();
    parser_->header_limit(s_.options.max_header_bytes);
    parser_->body_limit(s_.options.max_body_bytes);
    stream_.expires_never();
    reading_ = true;
    read_timed_out_ = false;
    armReadTimer(served_ == 0 ? std::min(s_.options.first_header_timeout, s_.options.header_timeout)
                              : s_.options.header_timeout);
    http::async_read_header(stream_, buffer_, *parser_,
                            beast::bind_front_handler(&HttpSession::onReadHeader, shared_from_this()));
  }

  void armReadTimer(std::chrono::milliseconds timeout) {
    read_timer_.expires_after(timeout);
    read_timer_.async_wait([weak = weak_from_this()](error_code ec) {
      if (ec) return;
      if (auto self = weak.lock()) self->onReadTimeout();
    });
  }

  // Our own timer instead of tcp_stream's expiry so that the socket survives the timeout and the
  // client can be told 408.
  void onReadTimeout() {
    if (!reading_) return;
    read_timed_out_ = true;
    error_code ec;
    stream_.socket().cancel(ec);
  }

  void onReadHeader(error_code ec, std::size_t) {
    if (read_timed_out_) return onTimedOut();
    if (ec) return onReadError(ec);
    if (overloaded_) {  // answer without reading a body that may be large
      stopReading();
      bump(s_.metrics.rejected_503);
      return sendFinal(problem(parser_->get().version(), http::status::service_unavailable, "too many connections"));
    }
    if (parser_->is_done()) return onRequest();
    const auto& req = parser_->get();
    if (iequals(ssv(req[http::field::expect]), "100-continue")) {
      // The client waits for this before sending the body (curl does for large uploads).
      static const std::string kContinue = "HTTP/1.1 100 Continue\r\n\r\n";
      read_timer_.cancel();
      stream_.expires_after(s_.options.write_timeout);
      net::async_write(stream_, net::buffer(kContinue), [self = shared_from_this()](error_code ec, std::size_t) {
        if (ec) return self->closeNow();
        self->stream_.expires_never();
        self->readBody();
      });
      return;
    }
    readBody();
  }

  void readBody() {
    armReadTimer(s_.options.body_timeout);
    http::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&HttpSession::onReadBody, shared_from_this()));
  }

  void onReadBody(error_code ec, std::size_t) {
    if (read_timed_out_) return onTimedOut();
    if (ec) return onReadError(ec);
    onRequest();
  }

  void stopReading() {
    reading_ = false;
    read_timer_.cancel();
  }

  void onTimedOut() {
    stopReading();
    if (!receivedSome()) return closeNow();  // idle keep-alive connection: nothing to answer
    bump(s_.metrics.rejected_408);
    sendFinal(problem(11, http::status::request_timeout, "request not received in time"));
  }

  void onReadError(error_code ec) {
    stopReading();
    if (ec == http::error::body_limit) {
      bump(s_.metrics.rejected_413);
      return sendFinal(problem(11, http::status::payload_too_large,
                               "request body exceeds " + std::to_string(s_.options.max_body_bytes) + " bytes"));
    }
    if (ec == http::error::header_limit) {
      bump(s_.metrics.rejected_431);
      return sendFinal(problem(11, http::status::request_header_fields_too_large,
                               "request header exceeds " + std::to_string(s_.options.max_header_bytes) + " bytes"));
    }
    if (!isDisconnect(ec) && isHttpParseError(ec)) {
      bump(s_.metrics.rejected_400);
      return sendFinal(problem(11, http::status::bad_request, "malformed HTTP request: " + ec.message()));
    }
    closeNow();
  }

  void onRequest() {
    stopReading();
    bump(s_.metrics.total_requests);
    ++served_;
    Request req = parser_->release();
    parser_.reset();
    if (s_.ws && websocket::is_upgrade(req)) return onUpgradeRequest(std::move(req));

    const bool head = req.method() == http::verb::head;
    const bool keep_alive = req.keep_alive();
    const unsigned version = req.version();
    const std::string& live = s_.options.liveness_path;
    if (!live.empty() && ssv(req.target()) == live && (head || req.method() == http::verb::get)) {
      // On this strand, whatever the workers are doing (ServerOptions::liveness_path).
      if (version == 11 && keep_alive && !shutting_down_ && !s_.isStopping()) {
        // The common case (a probe or balancer on a kept-alive HTTP/1.1 connection): the answer
        // is constant bytes, written as they are. Building a Response (its header fields and
        // body allocated, then serialized) for them was most of what a probe cost.
        stream_.expires_after(s_.options.write_timeout);
        const std::string_view bytes = head ? kLivenessHeadAnswer : kLivenessAnswer;
        net::async_write(stream_, net::const_buffer(bytes.data(), bytes.size()),
                         beast::bind_front_handler(&HttpSession::onWrite, shared_from_this(), true));
        return;
      }
      Response res = makeTextResponse(req, http::status::ok, "ok\n");
      res.set(http::field::cache_control, "no-store");
      return onResponse(std::move(res), head, keep_alive);
    }
    net::post(*s_.pool, [self = shared_from_this(), req = std::move(req), head, keep_alive, version]() mutable {
      lowerWorkerPriority(self->s_.options.worker_nice);
      HttpResponse res;
      try {
        res = self->s_.http(std::move(req));
      } catch (...) {
        bump(self->s_.metrics.handler_errors);
        res = problem(version, http::status::internal_server_error, "internal server error");
      }
      net::post(self->stream_.get_executor(), [self, res = std::move(res), head, keep_alive]() mutable {
        self->onResponse(std::move(res), head, keep_alive);
      });
    });
  }

  void onResponse(HttpResponse res, bool head, bool request_keep_alive) {
    bool keep = false;
    std::visit(
        [&](auto& r) {
          keep = request_keep_alive && r.keep_alive() && !shutting_down_ && !s_.isStopping();
          r.keep_alive(keep);
          if (r.find(http::field::content_length) == r.end() && r.find(http::field::transfer_encoding) == r.end())
            r.prepare_payload();
        },
        res);
    if (head) {  // same header, no body (Content-Length stays that of the GET)
      if (auto* file = std::get_if<FileResponse>(&res)) {
        Response bare{std::move(file->base())};
        res = std::move(bare);
      } else {
        std::get<Response>(res).body().clear();
      }
    }
    if (auto* r = std::get_if<Response>(&res))
      res_.emplace<Response>(std::move(*r));
    else
      res_.emplace<FileResponse>(std::move(std::get<FileResponse>(res)));
    doWrite(keep);
  }

  void onUpgradeRequest(Request req) {
    const auto& origins = s_.options.allowed_origins;
    if (!origins.empty()) {
      auto it = req.find(http::field::origin);
      if (it != req.end()) {
        const std::string_view origin = ssv(it->value());
        if (std::none_of(origins.begin(), origins.end(), [&](const std::string& o) { return iequals(o, origin); })) {
          bump(s_.metrics.rejected_403);
          return sendFinal(problem(req.version(), http::status::forbidden, "origin not allowed"));
        }
      }
    }
    auto shared_req = std::make_shared<Request>(std::move(req));
    net::post(*s_.pool, [self = shared_from_this(), shared_req]() mutable {
      lowerWorkerPriority(self->s_.options.worker_nice);
      UpgradeDecision decision;
      try {
        decision = self->s_.ws->onUpgrade(*shared_req);
      } catch (...) {
        bump(self->s_.metrics.handler_errors);
        decision = UpgradeDecision::reject(http::status::internal_server_error, "internal server error\n");
      }
      net::post(self->stream_.get_executor(), [self, shared_req, decision = std::move(decision)]() mutable {
        self->onUpgradeDecision(std::move(*shared_req), std::move(decision));
      });
    });
  }

  void onUpgradeDecision(Request req, UpgradeDecision decision) {
    if (shutting_down_ || s_.isStopping()) {
      bump(s_.metrics.rejected_503);
      return sendFinal(problem(req.version(), http::status::service_unavailable, "server shutting down"));
    }
    if (!decision.accepted()) {
      Response res = makeTextResponse(req, decision.status, std::move(decision.body));
      res.keep_alive(false);
      return sendFinal(std::move(res));
    }
    if (!decision.subprotocol.empty()) {
      const auto offered = offeredSubprotocols(req);
      if (std::find(offered.begin(), offered.end(), decision.subprotocol) == offered.end()) {
        bump(s_.metrics.handler_errors);  // the application chose a subprotocol the client did not offer
        return sendFinal(problem(req.version(), http::status::internal_server_error, "internal server error"));
      }
    }
    // The global outbound budget nearly spent: no new subscribers until the readers catch up.
    const std::size_t budget = s_.options.ws_total_queue_bytes;
    if (budget != 0 && s_.metrics.ws_queued_bytes.load() > budget / 4 * 3) {
      bump(s_.metrics.rejected_503);
      Response res = problem(req.version(), http::status::service_unavailable,
                             "the server's outbound WebSocket buffers are nearly full; try again shortly");
      res.set(http::field::retry_after, "5");
      return sendFinal(std::move(res));
    }
    const std::string client = clientAddress(req);
    if (!s_.acquireAddress(client, true, s_.options.max_websockets_per_address)) {
      bump(s_.metrics.rejected_429);
      Response res = problem(req.version(), http::status::too_many_requests, "too many WebSockets from this address");
      res.set(http::field::retry_after, "5");
      return sendFinal(std::move(res));
    }
    WebSocketAddressSlot address_slot(s_, client);
    read_timer_.cancel();
    // The WebSocket session takes the socket (and the connection slot); this session ends here.
    startWebSocketSession(s_, stream_.release_socket(), std::move(slot_), std::move(address_slot), std::move(req),
                          std::move(decision.subprotocol), remote_);
  }

  /// The client's address: the peer's, or for a trusted proxy the last X-Forwarded-For entry it
  /// added (the one address in that header the proxy vouches for).
  std::string clientAddress(const Request& req) const {
    const std::string peer = remote_.address().to_string();
    if (!s_.isTrustedProxy(remote_.address())) return peer;
    std::string_view xff = ssv(req["X-Forwarded-For"]);
    if (const size_t comma = xff.rfind(','); comma != std::string_view::npos) xff = xff.substr(comma + 1);
    while (!xff.empty() && xff.front() == ' ') xff.remove_prefix(1);
    while (!xff.empty() && xff.back() == ' ') xff.remove_suffix(1);
    error_code ec;
    const net::ip::address a = net::ip::make_address(std::string(xff), ec);
    return ec ? peer : a.to_string();
  }

  /// Writes a last response, then closes gracefully.
  void sendFinal(Response res) {
    res.keep_alive(false);
    res_.emplace<Response>(std::move(res));
    doWrite(false);
  }

  void doWrite(bool keep_alive) {
    stream_.expires_after(s_.options.write_timeout);
    std::visit(
        [&](auto& r) {
          using T = std::decay_t<decltype(r)>;
          if constexpr (!std::is_same_v<T, std::monostate>) {
            http::async_write(stream_, r,
                              beast::bind_front_handler(&HttpSession::onWrite, shared_from_this(), keep_alive));
          }
        },
        res_);
  }

  void onWrite(bool keep_alive, error_code ec, std::size_t) {
    res_.emplace<std::monostate>();
    if (ec) return closeNow();
    if (!keep_alive) return lingerAndClose();
    doRead();
  }

  /// Half-closes, then discards what the client still sends (at most linger_timeout) so that
  /// closing with unread input does not reset the connection before the client read our answer.
  void lingerAndClose() {
    error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
    if (ec) return closeNow();
    stream_.expires_after(s_.options.linger_timeout);
    doLinger();
  }
  void doLinger() {
    stream_.async_read_some(net::buffer(linger_buffer_), [self = shared_from_this()](error_code ec, std::size_t) {
      if (ec) return self->closeNow();
      self->doLinger();
    });
  }

  void closeNow() {
    reading_ = false;
    read_timer_.cancel();
    error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_both, ec);
    stream_.socket().close(ec);
  }

  Server::Impl& s_;
  ConnectionSlot slot_;
  std::uint64_t id_;
  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  net::steady_timer read_timer_;
  std::variant<std::monostate, Response, FileResponse> res_;  // the response being written
  std::array<char, 4096> linger_buffer_{};
  tcp::endpoint remote_;
  bool overloaded_;
  bool over_address_limit_;
  std::uint64_t served_ = 0;  // requests read on this connection
  bool reading_ = false;
  bool read_timed_out_ = false;
  bool shutting_down_ = false;
};

//------------------------------------------------------------------------------------------------
// Listener

}  // namespace

void startHttpSession(Server::Impl& server, tcp::socket&& socket, bool overloaded, std::string address,
                      bool over_address_limit) {
  std::make_shared<HttpSession>(server, std::move(socket), overloaded, std::move(address), over_address_limit)->run();
}

}  // namespace flexi::server::detail
