// sail::client::Connection: a blocking protocol client of saild (the wire
// format of docs/protocol.md). Used by sailctl's daemon commands and by tests.
//
// Addresses: a Unix socket path, or "tcp://127.0.0.1:PORT" (then a token is
// needed: the `token` argument, else the file named by $SAIL_TOKEN_FILE).
// The greeting is checked on Open: a daemon speaking another protocol version
// is refused with kUnsupported.
//
// Errors: transport problems (cannot connect, daemon closed the connection,
// malformed frames) are a non-OK Status; a daemon's error reply is a Reply
// with ok == false (its WireError says what was wrong).
// Thread-safety: one thread uses a Connection at a time.
#ifndef SAIL_CLIENT_CONNECTION_H_
#define SAIL_CLIENT_CONNECTION_H_

#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "protocol/frame.h"
#include "protocol/message.h"
#include "util/status.h"

namespace sail::client {

class Connection {
 public:
  static StatusOr<std::unique_ptr<Connection>> Open(const std::string& address, std::string token = "");
  ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  const protocol::Greeting& greeting() const noexcept { return greeting_; }

  // Sends one request (pipelining: several may be sent before their replies).
  Status Send(std::string_view cmd, const nlohmann::json& args, std::string_view payload = {});
  // Sends raw bytes (tests of malformed input).
  Status SendRaw(std::string_view bytes);
  // The next frame from the daemon: a reply or a watch event.
  StatusOr<protocol::Reply> Receive();
  // Send + Receive until the reply (events in between are dropped).
  StatusOr<protocol::Reply> Call(std::string_view cmd, const nlohmann::json& args = nlohmann::json::object(),
                                 std::string_view payload = {});
  int fd() const noexcept { return fd_; }

 private:
  explicit Connection(int fd) : fd_(fd), decoder_({protocol::kMaxReplyHeader, protocol::kMaxReplyPayload}) {}
  int fd_;
  protocol::FrameDecoder decoder_;
  protocol::Greeting greeting_;
};

// Resolves sailctl's daemon address: --socket, else $SAIL_SOCKET.
StatusOr<std::string> ResolveAddress(const std::string& socket_option);

// "code: message" of an error reply, on one line.
std::string DescribeError(const protocol::WireError& e);

}  // namespace sail::client

#endif  // SAIL_CLIENT_CONNECTION_H_
