// The WebSocket side of a connection (server/transport/server.h for the contract): the
// application's Connection handle, the per-connection outbound queue with one write in flight, the
// global outbound budget, the message rate limit, close handshakes and the stop protocol.
#include "server/transport/server_impl.h"

namespace flexi::server::detail {
namespace {

//------------------------------------------------------------------------------------------------
// WebSocket

class WebSocketSession;

/// The application's handle (see Connection). Holds the session weakly: keeping a handle does
/// not keep the socket.
class ConnectionHandle final : public Connection {
 public:
  ConnectionHandle(std::uint64_t id, tcp::endpoint remote, Request upgrade, std::string subprotocol)
      : id_(id), remote_(std::move(remote)), upgrade_(std::move(upgrade)), subprotocol_(std::move(subprotocol)) {}

  void send(std::string payload, bool binary) override;
  void sendLatest(std::vector<Message> messages, std::uint8_t slot) override;
  void close(std::uint16_t code, std::string reason) override;
  std::uint64_t id() const override { return id_; }
  const tcp::endpoint& remoteEndpoint() const override { return remote_; }
  const Request& upgradeRequest() const override { return upgrade_; }
  const std::string& subprotocol() const override { return subprotocol_; }
  bool isOpen() const override { return open_.load(std::memory_order_acquire); }

  std::weak_ptr<WebSocketSession> session;
  std::atomic<bool> open_{false};

 private:
  std::uint64_t id_;
  tcp::endpoint remote_;
  Request upgrade_;
  std::string subprotocol_;
};

class WebSocketSession final : public SessionBase, public std::enable_shared_from_this<WebSocketSession> {
 public:
  WebSocketSession(Server::Impl& server, tcp::socket&& socket, ConnectionSlot slot, WebSocketAddressSlot address_slot,
                   Request upgrade, std::string subprotocol, tcp::endpoint remote)
      : s_(server),
        slot_(std::move(slot)),
        address_slot_(std::move(address_slot)),
        id_(server.next_id.fetch_add(1)),
        ws_(std::move(socket)),
        serial_(net::make_strand(*server.pool)),
        close_timer_(ws_.get_executor()),
        handle_(std::make_shared<ConnectionHandle>(id_, std::move(remote), std::move(upgrade), std::move(subprotocol))),
        tokens_(burst()),
        last_refill_(Clock::now()) {}

  ~WebSocketSession() override {
    if (accepted_) s_.metrics.open_websockets.fetch_sub(1);
    releaseOutbound(queued_bytes_.load(), queue_.size());  // whatever was still queued
    s_.unregisterSession(id_);
  }

  std::size_t queuedBytes() const override { return queued_bytes_.load(std::memory_order_relaxed); }
  bool isShedding() const override { return shedding_.load(); }
  bool shed() override {
    if (shedding_.exchange(true)) return false;
    net::post(ws_.get_executor(), [self = shared_from_this()] {
      if (self->finished_ || self->close_started_) return;
      bump(self->s_.metrics.budget_closes);
      self->tooSlow();
    });
    return true;
  }

  void run() {
    handle_->session = weak_from_this();
    if (s_.registerSession(id_, weak_from_this())) shutdown_pending_ = true;
    const ServerOptions& o = s_.options;
    websocket::stream_base::timeout timeouts{};
    timeouts.handshake_timeout = o.ws_handshake_timeout;
    if (o.ws_idle_timeout.count() > 0) {
      timeouts.idle_timeout = o.ws_idle_timeout;
      timeouts.keep_alive_pings = true;
    } else {
      timeouts.idle_timeout = websocket::stream_base::none();
      timeouts.keep_alive_pings = false;
    }
    // The websocket stream runs its own timers; the tcp_stream's must be off.
    beast::get_lowest_layer(ws_).expires_never();
    ws_.set_option(timeouts);
    ws_.read_message_max(0);  // enforced in onRead (see doRead)
    ws_.set_option(websocket::stream_base::decorator([sub = handle_->subprotocol()](websocket::response_type& res) {
      res.set(http::field::server, "flexistickers");
      if (!sub.empty()) res.set(http::field::sec_websocket_protocol, sub);
    }));
    ws_.async_accept(handle_->upgradeRequest(), beast::bind_front_handler(&WebSocketSession::onAccept, shared_from_this()));
  }

  void beginShutdown() override {
    net::post(ws_.get_executor(), [self = shared_from_this()] {
      if (!self->accepted_) {
        self->shutdown_pending_ = true;
        return;
      }
      self->startClose(websocket::close_code::going_away, "server shutting down", /*drain=*/true);
    });
  }
  void forceClose() override {
    net::post(ws_.get_executor(), [self = shared_from_this()] { self->teardown(); });
  }

  /// From any thread (ConnectionHandle).
  void postSend(std::string payload, bool binary) {
    net::post(ws_.get_executor(), [self = shared_from_this(), payload = std::move(payload), binary]() mutable {
      self->enqueue(std::move(payload), binary);
    });
  }
  void postSendLatest(std::vector<Connection::Message> messages, std::uint8_t slot) {
    net::post(ws_.get_executor(), [self = shared_from_this(), messages = std::move(messages), slot]() mutable {
      if (self->replaceGroup(messages, slot)) return;
      const std::uint64_t group = self->next_group_++;
      for (Connection::Message& m : messages) self->enqueue(std::move(m.first), m.second, slot, group);
    });
  }
  void postClose(std::uint16_t code, std::string reason) {
    net::post(ws_.get_executor(), [self = shared_from_this(), code, reason = std::move(reason)]() mutable {
      self->appClose(code, std::move(reason));
    });
  }

 private:
  /// Connection::sendLatest: puts `messages` in the place of the last group queued with `slot`
  /// when none of that group is being written (and it has as many messages); false otherwise. A
  /// newer group larger than the one it replaces is held to the bounds enqueue() keeps: over this
  /// connection's, or over the server-wide budget as its slowest reader, the connection is closed
  /// as too slow (true: nothing more to do).
  bool replaceGroup(std::vector<Connection::Message>& messages, std::uint8_t slot) {
    if (finished_ || close_started_ || close_after_drain_ || !accepted_) return true;  // dropped, as send() does
    const std::size_t first = writing_ ? 1 : 0;
    std::size_t end = queue_.size();
    while (end > 0 && queue_[end - 1].slot != slot) --end;
    if (end == 0) return false;
    const std::uint64_t group = queue_[end - 1].group;
    std::size_t begin = end - 1;
    while (begin > 0 && queue_[begin - 1].slot == slot && queue_[begin - 1].group == group) --begin;
    if (begin < first || end - begin != messages.size()) return false;
    std::size_t old_bytes = 0, new_bytes = 0;
    for (std::size_t k = 0; k < messages.size(); ++k) {
      old_bytes += queue_[begin + k].data.size();
      new_bytes += messages[k].first.size();
    }
    if (new_bytes > old_bytes) {
      const std::size_t growth = new_bytes - old_bytes;
      const std::size_t bytes = queued_bytes_ + growth;
      const ServerOptions& o = s_.options;
      // As in enqueue(): a queue holding nothing but this group takes it whatever its size.
      if (queue_.size() > messages.size() && bytes > o.ws_max_queue_bytes) {
        tooSlow();
        return true;
      }
      const std::uint64_t total_bytes = s_.metrics.ws_queued_bytes.fetch_add(growth) + growth;
      if (o.ws_total_queue_bytes != 0 && total_bytes > o.ws_total_queue_bytes && s_.shedSlowest(id_, bytes)) {
        s_.metrics.ws_queued_bytes.fetch_sub(growth);
        if (!shedding_.exchange(true)) bump(s_.metrics.budget_closes);
        tooSlow();
        return true;
      }
    } else {
      s_.metrics.ws_queued_bytes.fetch_sub(old_bytes - new_bytes);
    }
    queued_bytes_ = queued_bytes_ - old_bytes + new_bytes;
    for (std::size_t k = 0; k < messages.size(); ++k) {
      Outgoing& out = queue_[begin + k];
      out.data = std::move(messages[k].first);
      out.binary = messages[k].second;
      bump(s_.metrics.ws_messages_replaced);
    }
    return true;
  }

  void enqueue(std::string payload, bool binary, std::uint8_t slot = 0, std::uint64_t group = 0) {
    if (finished_ || close_started_ || close_after_drain_ || !accepted_) return;
    const ServerOptions& o = s_.options;
    const std::size_t size = payload.size();
    const std::size_t bytes = queued_bytes_ + size;
    // A single message is always accepted into an empty queue, whatever its size (as far as this
    // connection's own bounds go).
    if (!queue_.empty() && (queue_.size() + 1 > o.ws_max_queue_messages || bytes > o.ws_max_queue_bytes)) {
      tooSlow();
      return;
    }
    // The server-wide budget: over it, the slowest reader goes (this one, or the one shed).
    const std::uint64_t total_bytes = s_.metrics.ws_queued_bytes.fetch_add(size) + size;
    const std::uint64_t total_messages = s_.metrics.ws_queued_messages.fetch_add(1) + 1;
    if (((o.ws_total_queue_bytes != 0 && total_bytes > o.ws_total_queue_bytes) ||
         (o.ws_total_queue_messages != 0 && total_messages > o.ws_total_queue_messages)) &&
        s_.shedSlowest(id_, bytes)) {
      releaseOutbound(size, 1);
      if (!shedding_.exchange(true)) bump(s_.metrics.budget_closes);
      tooSlow();
      return;
    }
    queued_bytes_ = bytes;
    queue_.push_back({std::move(payload), binary, slot, group});
    s_.metrics.noteQueueDepth(queue_.size());
    if (!writing_) doWrite();
  }

  void appClose(std::uint16_t code, std::string reason) {
    if (reason.size() > 123) reason.resize(123);  // a close frame's payload is at most 125 bytes
    startClose(websocket::close_code(code), std::move(reason), /*drain=*/true);
  }

  static constexpr std::size_t kReadChunk = 64 * 1024;

  struct Outgoing {
    std::string data;
    bool binary;
    std::uint8_t slot = 0;    // Connection::sendLatest's, 0 for send
    std::uint64_t group = 0;  // messages of one sendLatest call share it
  };

  double burst() const {
    const ServerOptions& o = s_.options;
    return o.ws_message_burst > 0 ? o.ws_message_burst : std::max(1.0, o.ws_messages_per_second);
  }

  /// Token bucket: true when this message is within the rate.
  bool takeToken() {
    const double rate = s_.options.ws_messages_per_second;
    if (rate <= 0) return true;
    const Clock::time_point now = Clock::now();
    tokens_ = std::min(burst(), tokens_ + std::chrono::duration<double>(now - last_refill_).count() * rate);
    last_refill_ = now;
    if (tokens_ < 1.0) return false;
    tokens_ -= 1.0;
    return true;
  }

  /// Runs `fn(handler)` on this connection's serial executor of the worker pool; a throw closes
  /// the connection with 1011.
  template <typename Fn>
  void toWorker(Fn fn) {
    net::post(serial_, [self = shared_from_this(), fn = std::move(fn)]() mutable {
      lowerWorkerPriority(self->s_.options.worker_nice);
      try {
        fn(*self->s_.ws);
      } catch (...) {
        bump(self->s_.metrics.handler_errors);
        self->handle_->close(websocket::close_code::internal_error, "internal error");
      }
    });
  }

  void onAccept(error_code ec) {
    if (ec) {
      finished_ = true;  // no onOpen, so no onClose; the socket closes with this object
      return;
    }
    accepted_ = true;
    handle_->open_.store(true, std::memory_order_release);
    s_.metrics.open_websockets.fetch_add(1);
    bump(s_.metrics.total_websockets);
    toWorker([conn = handle()](WebSocketHandler& h) { h.onOpen(conn); });
    if (shutdown_pending_ || s_.isStopping())
      startClose(websocket::close_code::going_away, "server shutting down", /*drain=*/true);
    doRead();
  }

  std::shared_ptr<Connection> handle() const { return handle_; }

  // Messages are read in chunks and the size limit enforced here rather than with Beast's
  // read_message_max: Beast fails an oversize message by sending 1009 and closing the socket with
  // the rest of the client's data unread (its teardown stops after one read), so the client gets a
  // reset instead of the close frame. A regular closing handshake reads up to the client's close.
  void doRead() {
    read_in_flight_ = true;
    ws_.async_read_some(buffer_, kReadChunk, beast::bind_front_handler(&WebSocketSession::onRead, shared_from_this()));
  }

  void onRead(error_code ec, std::size_t) {
    read_in_flight_ = false;
    if (ec) {
      finish(ec);
      return;
    }
    if (close_started_ || close_after_drain_) {  // closing: discard, keep reading until the close completes
      buffer_.consume(buffer_.size());
      doRead();
      return;
    }
    if (buffer_.size() > s_.options.max_ws_message_bytes) {
      buffer_.consume(buffer_.size());
      bump(s_.metrics.ws_too_big_closes);
      // No further read: the close operation reads (and drops) the rest until the client's close.
      startClose(websocket::close_code::too_big, "message too big", /*drain=*/false);
      return;
    }
    if (!ws_.is_message_done()) {
      doRead();
      return;
    }
    bump(s_.metrics.ws_messages_in);
    if (rate_closing_) {  // closing for the rate limit: nothing more reaches the handler
      buffer_.consume(buffer_.size());
      doRead();
      return;
    }
    if (!takeToken()) {
      buffer_.consume(buffer_.size());
      bump(s_.metrics.rate_limited_messages);
      if (s_.options.ws_rate_limit_action == RateLimitAction::kClose) {
        // Through the serial executor: the messages accepted before this one are handled and
        // their answers queued first; then the queue drains and the close goes out.
        rate_closing_ = true;
        net::post(serial_, [self = shared_from_this()] {
          net::post(self->ws_.get_executor(), [self] {
            self->startClose(websocket::close_code::policy_error, "rate limit exceeded", /*drain=*/true);
          });
        });
      } else {
        toWorker([conn = handle()](WebSocketHandler& h) { h.onRateLimited(conn); });
      }
      doRead();
      return;
    }
    std::string payload = beast::buffers_to_string(buffer_.data());
    buffer_.consume(buffer_.size());
    const bool binary = ws_.got_binary();
    ++pending_in_;
    net::post(serial_, [self = shared_from_this(), payload = std::move(payload), binary]() mutable {
      lowerWorkerPriority(self->s_.options.worker_nice);
      try {
        self->s_.ws->onMessage(self->handle_, std::move(payload), binary);
      } catch (...) {
        bump(self->s_.metrics.handler_errors);
        self->handle_->close(websocket::close_code::internal_error, "internal error");
      }
      net::post(self->ws_.get_executor(), [self] { self->onMessageHandled(); });
    });
    if (pending_in_ >= std::max<std::size_t>(1, s_.options.ws_max_pending_messages)) {
      read_paused_ = true;  // backpressure: resume when the handler catches up
      return;
    }
    doRead();
  }

  void onMessageHandled() {
    --pending_in_;
    if (read_paused_ && !finished_ && !close_started_) {
      read_paused_ = false;
      doRead();
    }
  }

  void doWrite() {
    writing_ = true;
    Outgoing& m = queue_.front();
    ws_.text(!m.binary);
    ws_.async_write(net::buffer(m.data), beast::bind_front_handler(&WebSocketSession::onWrite, shared_from_this()));
  }

  void onWrite(error_code ec, std::size_t) {
    writing_ = false;
    if (ec) {
      releaseOutbound(queued_bytes_.load(), queue_.size());
      queue_.clear();
      queued_bytes_ = 0;
      teardown();  // the peer is gone or timed out; the read side finishes the session
      return;
    }
    if (queue_.empty()) return;  // finished meanwhile
    bump(s_.metrics.ws_messages_out);
    queued_bytes_ -= queue_.front().data.size();
    releaseOutbound(queue_.front().data.size(), 1);
    queue_.pop_front();
    if (close_started_) return;
    if (!queue_.empty()) {
      doWrite();
    } else if (close_after_drain_) {
      close_after_drain_ = false;
      doClose();
    }
  }

  /// Drops everything not yet on the wire (the message being written stays until its write completes).
  void dropQueued() {
    while (queue_.size() > (writing_ ? 1u : 0u)) {
      queued_bytes_ -= queue_.back().data.size();
      releaseOutbound(queue_.back().data.size(), 1);
      queue_.pop_back();
    }
  }

  /// Gives bytes and messages that left the queue back to the global budget.
  void releaseOutbound(std::size_t bytes, std::size_t messages) {
    s_.metrics.ws_queued_bytes.fetch_sub(bytes);
    s_.metrics.ws_queued_messages.fetch_sub(messages);
  }

  void tooSlow() {
    bump(s_.metrics.slow_client_closes);
    dropQueued();
    startClose(websocket::close_code::policy_error, "client is too slow", /*drain=*/false);
  }

  /// Begins the closing handshake (after the queue drains when `drain`); the first close wins.
  void startClose(websocket::close_code code, std::string reason, bool drain) {
    if (close_started_ || close_after_drain_ || finished_) return;
    handle_->open_.store(false, std::memory_order_release);
    our_close_ = websocket::close_reason(code, reason);
    armCloseTimer();
    if (drain && (writing_ || !queue_.empty())) {
      close_after_drain_ = true;
      return;
    }
    doClose();
  }

  void doClose() {
    close_started_ = true;
    ws_.async_close(*our_close_, beast::bind_front_handler(&WebSocketSession::onCloseSent, shared_from_this()));
  }

  void onCloseSent(error_code ec) {
    // With a read pending, that read completes (error::closed) and finishes the session; without
    // one (reads paused), the close operation did the reading.
    if (!read_in_flight_) finish(ec ? ec : error_code(websocket::error::closed));
  }

  void armCloseTimer() {
    close_timer_.expires_after(s_.options.ws_close_timeout);
    close_timer_.async_wait([weak = weak_from_this()](error_code ec) {
      if (ec) return;
      if (auto self = weak.lock()) self->teardown();
    });
  }

  void teardown() { beast::get_lowest_layer(ws_).close(); }

  void finish(error_code ec) {
    if (finished_) return;
    finished_ = true;
    handle_->open_.store(false, std::memory_order_release);
    close_timer_.cancel();
    dropQueued();
    if (!accepted_) return;
    CloseInfo info;
    if (our_close_) {
      info.code = static_cast<std::uint16_t>(our_close_->code);
      info.reason = std::string(our_close_->reason.c_str());
      if (ec != websocket::error::closed) info.error = ec.message();
    } else if (ec == websocket::error::closed) {
      info.code = static_cast<std::uint16_t>(ws_.reason().code);
      info.reason = std::string(ws_.reason().reason.c_str());
      info.by_peer = true;
    } else {
      info.error = ec.message();
    }
    toWorker([conn = handle(), info = std::move(info)](WebSocketHandler& h) {
      try {
        h.onClose(conn, info);
      } catch (...) {  // nothing left to close
      }
    });
  }

  Server::Impl& s_;
  ConnectionSlot slot_;
  WebSocketAddressSlot address_slot_;
  std::uint64_t id_;
  websocket::stream<beast::tcp_stream> ws_;
  beast::flat_buffer buffer_;
  net::strand<net::thread_pool::executor_type> serial_;  // this connection's handler calls, in order
  net::steady_timer close_timer_;
  std::shared_ptr<ConnectionHandle> handle_;

  std::deque<Outgoing> queue_;  // front is being written when writing_
  std::uint64_t next_group_ = 1;  // of sendLatest groups
  std::atomic<std::size_t> queued_bytes_{0};  // written on the strand, read by shedSlowest
  std::atomic<bool> shedding_{false};         // closing for the global budget
  bool writing_ = false;

  bool accepted_ = false;
  bool shutdown_pending_ = false;   // stop() came before the handshake finished
  bool close_after_drain_ = false;  // close once the queue is empty
  bool close_started_ = false;      // async_close issued
  bool finished_ = false;           // read loop over; onClose posted
  bool read_in_flight_ = false;
  bool read_paused_ = false;
  bool rate_closing_ = false;  // over the rate with RateLimitAction::kClose: close pending
  std::size_t pending_in_ = 0;  // messages posted to the handler, not yet handled
  std::optional<websocket::close_reason> our_close_;

  double tokens_;
  Clock::time_point last_refill_;
};

void ConnectionHandle::send(std::string payload, bool binary) {
  if (!isOpen()) return;
  if (auto s = session.lock()) s->postSend(std::move(payload), binary);
}

void ConnectionHandle::sendLatest(std::vector<Message> messages, std::uint8_t slot) {
  if (!isOpen()) return;
  if (auto s = session.lock()) s->postSendLatest(std::move(messages), slot);
}

void ConnectionHandle::close(std::uint16_t code, std::string reason) {
  if (auto s = session.lock()) s->postClose(code, std::move(reason));
}

//------------------------------------------------------------------------------------------------
// HTTP

}  // namespace

void startWebSocketSession(Server::Impl& server, tcp::socket&& socket, ConnectionSlot slot,
                           WebSocketAddressSlot address_slot, Request upgrade, std::string subprotocol,
                           tcp::endpoint remote) {
  std::make_shared<WebSocketSession>(server, std::move(socket), std::move(slot), std::move(address_slot),
                                     std::move(upgrade), std::move(subprotocol), std::move(remote))
      ->run();
}

}  // namespace flexi::server::detail
