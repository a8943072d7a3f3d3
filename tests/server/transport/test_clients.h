#pragma once
// Beast clients for the transport tests: every operation runs on the client's own io_context with
// a deadline (the tcp_stream expiry), so a broken server fails a test instead of hanging it.

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include <chrono>
#include <functional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace flexi::server::test {

namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;
using error_code = boost::system::error_code;
using namespace std::chrono_literals;

/// Polls `pred` every 2 ms until it holds or `timeout` passes; returns its last value.
inline bool waitFor(const std::function<bool()>& pred, std::chrono::milliseconds timeout = 5000ms) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (!pred()) {
    if (std::chrono::steady_clock::now() > end) return pred();
    std::this_thread::sleep_for(2ms);
  }
  return true;
}

inline tcp::endpoint loopback(std::uint16_t port) { return {net::ip::make_address("127.0.0.1"), port}; }

/// Starts `op` (which takes a completion handler), runs the io_context until it completes.
template <typename Op>
error_code runOp(net::io_context& ioc, Op op) {
  error_code result = net::error::would_block;
  op([&](error_code ec, auto&&...) { result = ec; });
  ioc.restart();
  ioc.run();
  return result;
}

class HttpClient {
 public:
  explicit HttpClient(std::uint16_t port, std::chrono::milliseconds deadline = 5000ms) : deadline_(deadline) {
    stream.expires_after(deadline_);
    connect_error = runOp(ioc, [&](auto h) { stream.async_connect(loopback(port), h); });
  }

  error_code writeRaw(const std::string& bytes) {
    stream.expires_after(deadline_);
    return runOp(ioc, [&](auto h) { net::async_write(stream, net::buffer(bytes), h); });
  }

  error_code write(http::request<http::string_body> req) {
    req.prepare_payload();
    stream.expires_after(deadline_);
    return runOp(ioc, [&](auto h) { http::async_write(stream, req, h); });
  }

  /// Reads one response; `head` for a response to HEAD (no body follows).
  error_code read(http::response<http::string_body>& res, bool head = false) {
    http::response_parser<http::string_body> parser;
    parser.body_limit(1ull << 30);
    if (head) parser.skip(true);
    stream.expires_after(deadline_);
    error_code ec = runOp(ioc, [&](auto h) { http::async_read(stream, buffer, parser, h); });
    if (!ec) res = parser.release();
    return ec;
  }

  /// GET/POST... and read the answer; a failure leaves `error` set and returns an empty response.
  http::response<http::string_body> request(http::verb verb, const std::string& target, std::string body = {},
                                            bool keep_alive = true) {
    http::request<http::string_body> req{verb, target, 11};
    req.set(http::field::host, "127.0.0.1");
    req.keep_alive(keep_alive);
    req.body() = std::move(body);
    http::response<http::string_body> res;
    error = write(std::move(req));
    if (!error) error = read(res, verb == http::verb::head);
    return res;
  }

  /// True when the server closes the connection (EOF or reset) before the deadline, with nothing
  /// more to read first (anything read is appended to `extra`).
  bool closedByServer(std::string* extra = nullptr) {
    stream.expires_after(deadline_);
    for (;;) {
      char data[4096];
      std::size_t n = 0;
      error_code ec = net::error::would_block;
      stream.async_read_some(net::buffer(data), [&](error_code e, std::size_t k) {
        ec = e;
        n = k;
      });
      ioc.restart();
      ioc.run();
      if (!ec) {
        if (extra) extra->append(data, n);
        continue;
      }
      return ec == net::error::eof || ec == net::error::connection_reset;
    }
  }

  net::io_context ioc;
  beast::tcp_stream stream{ioc};
  beast::flat_buffer buffer;
  error_code connect_error;
  error_code error;

 private:
  std::chrono::milliseconds deadline_;
};

class WsClient {
 public:
  explicit WsClient(std::chrono::milliseconds deadline = 5000ms) : deadline_(deadline) {}

  /// TCP connect and WebSocket handshake. `subprotocols` goes into Sec-WebSocket-Protocol unless
  /// empty, `origin` into Origin unless empty. The server's answer is kept in `handshake_response`.
  error_code connect(std::uint16_t port, const std::string& target = "/ws",
                     const std::string& subprotocols = "flexistickers.v1", const std::string& origin = {}) {
    auto& tcp_layer = beast::get_lowest_layer(ws);
    tcp_layer.expires_after(deadline_);
    error_code ec = runOp(ioc, [&](auto h) { tcp_layer.async_connect(loopback(port), h); });
    if (ec) return ec;
    ws.set_option(websocket::stream_base::decorator([subprotocols, origin, extra = headers](websocket::request_type& req) {
      if (!subprotocols.empty()) req.set(http::field::sec_websocket_protocol, subprotocols);
      if (!origin.empty()) req.set(http::field::origin, origin);
      for (const auto& [k, v] : extra) req.set(k, v);
    }));
    ws.read_message_max(0);  // unlimited: the tests check the server's limits, not the client's
    tcp_layer.expires_after(deadline_);
    return runOp(ioc, [&](auto h) { ws.async_handshake(handshake_response, "127.0.0.1", target, h); });
  }

  error_code write(const std::string& payload, bool binary = false) {
    ws.binary(binary);
    beast::get_lowest_layer(ws).expires_after(deadline_);
    return runOp(ioc, [&](auto h) { ws.async_write(net::buffer(payload), h); });
  }

  struct Message {
    error_code ec;
    std::string data;
    bool binary = false;
  };
  Message read() {
    Message m;
    beast::flat_buffer buf;
    beast::get_lowest_layer(ws).expires_after(deadline_);
    m.ec = runOp(ioc, [&](auto h) { ws.async_read(buf, h); });
    if (!m.ec) {
      m.data = beast::buffers_to_string(buf.data());
      m.binary = ws.got_binary();
    }
    return m;
  }

  /// Reads until the server closes; returns its close code (0 when the connection ended without a
  /// close frame or the deadline passed). Counts the data messages read on the way.
  int readUntilClosed(std::size_t* messages = nullptr) {
    for (;;) {
      Message m = read();
      if (m.ec == websocket::error::closed) return static_cast<int>(ws.reason().code);
      last_error = m.ec;
      if (m.ec) return 0;
      if (messages) ++*messages;
    }
  }

  error_code close(std::uint16_t code = 1000) {
    beast::get_lowest_layer(ws).expires_after(deadline_);
    return runOp(ioc, [&](auto h) { ws.async_close(websocket::close_code(code), h); });
  }

  net::io_context ioc;
  websocket::stream<beast::tcp_stream> ws{ioc};
  websocket::response_type handshake_response;
  std::vector<std::pair<std::string, std::string>> headers;  // extra upgrade request headers
  error_code last_error;  // what ended readUntilClosed when it returned 0

 private:
  std::chrono::milliseconds deadline_;
};

}  // namespace flexi::server::test
