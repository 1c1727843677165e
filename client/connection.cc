#include "client/connection.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>

namespace sail::client {

StatusOr<std::string> ResolveAddress(const std::string& socket_option) {
  if (!socket_option.empty()) return socket_option;
  if (const char* env = std::getenv("SAIL_SOCKET"); env && *env) return std::string(env);
  return Status::InvalidArgument("no daemon address: pass --socket PATH or set SAIL_SOCKET");
}

std::string DescribeError(const protocol::WireError& e) {
  std::string m = std::string(protocol::WireCodeName(e.code)) + ": " + e.message;
  for (char& c : m) {
    if (c == '\n' || c == '\r') c = ' ';
  }
  return m;
}

namespace {

StatusOr<int> ConnectUnix(const std::string& path) {
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  if (path.size() >= sizeof addr.sun_path) return Status::InvalidArgument("socket path too long: " + path);
  std::memcpy(addr.sun_path, path.data(), path.size());
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return Status::FromErrno(errno, "socket");
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    const int err = errno;
    ::close(fd);
    return Status::FromErrno(err, "cannot connect to saild at " + path);
  }
  return fd;
}

// HOST:PORT with HOST an IPv4 literal or a bracketed IPv6 literal ([::1]),
// as saild's --tcp takes them.
StatusOr<int> ConnectTcp(const std::string& hostport) {
  const auto colon = hostport.rfind(':');
  if (colon == std::string::npos) return Status::InvalidArgument("tcp address needs HOST:PORT: " + hostport);
  std::string host = hostport.substr(0, colon);
  const int port = std::atoi(hostport.c_str() + colon + 1);
  if (port <= 0 || port > 65535) return Status::InvalidArgument("bad TCP port in " + hostport);
  sockaddr_storage addr{};
  socklen_t len = 0;
  const bool v6 = host.size() > 2 && host.front() == '[' && host.back() == ']';
  if (v6) {
    host = host.substr(1, host.size() - 2);
    auto* a6 = reinterpret_cast<sockaddr_in6*>(&addr);
    a6->sin6_family = AF_INET6;
    a6->sin6_port = htons(static_cast<uint16_t>(port));
    if (::inet_pton(AF_INET6, host.c_str(), &a6->sin6_addr) != 1) {
      return Status::InvalidArgument("tcp host is not an IPv6 address: [" + host + "]");
    }
    len = sizeof(sockaddr_in6);
  } else {
    auto* a4 = reinterpret_cast<sockaddr_in*>(&addr);
    a4->sin_family = AF_INET;
    a4->sin_port = htons(static_cast<uint16_t>(port));
    if (::inet_pton(AF_INET, host.c_str(), &a4->sin_addr) != 1) {
      return Status::InvalidArgument("tcp host must be an IPv4 address such as 127.0.0.1, or [::1]: " + host);
    }
    len = sizeof(sockaddr_in);
  }
  const int fd = ::socket(v6 ? AF_INET6 : AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return Status::FromErrno(errno, "socket");
  int one = 1;
  ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), len) != 0) {
    const int err = errno;
    ::close(fd);
    return Status::FromErrno(err, "cannot connect to saild at tcp://" + hostport);
  }
  return fd;
}

}  // namespace

StatusOr<std::unique_ptr<Connection>> Connection::Open(const std::string& address, std::string token) {
  const bool tcp = address.rfind("tcp://", 0) == 0;
  StatusOr<int> fd = tcp ? ConnectTcp(address.substr(6)) : ConnectUnix(address);
  if (!fd.ok()) return fd.status();
  std::unique_ptr<Connection> c(new Connection(*fd));
  auto greeting = c->Receive();
  if (!greeting.ok()) return greeting.status().WithContext("waiting for the greeting");
  (void)greeting;
  if (!c->greeting_.protocol) return Status::Internal("no greeting");
  if (tcp || c->greeting_.auth_required) {
    if (token.empty()) {
      const char* tf = std::getenv("SAIL_TOKEN_FILE");
      if (!tf || !*tf) return Status::InvalidArgument("TCP needs a token: set SAIL_TOKEN_FILE");
      std::ifstream f(tf);
      if (!f) return Status::NotFound(std::string("cannot read token file ") + tf);
      std::stringstream ss;
      ss << f.rdbuf();
      token = ss.str();
      while (!token.empty() && (token.back() == '\n' || token.back() == '\r' || token.back() == ' ')) {
        token.pop_back();
      }
    }
    auto r = c->Call("auth", {{"token", token}});
    if (!r.ok()) return r.status();
    if (!r->ok) return Status::FailedPrecondition("saild refused the token: " + DescribeError(r->error));
  }
  return c;
}

Connection::~Connection() { ::close(fd_); }

Status Connection::SendRaw(std::string_view bytes) {
  size_t off = 0;
  while (off < bytes.size()) {
    const ssize_t n = ::send(fd_, bytes.data() + off, bytes.size() - off, MSG_NOSIGNAL);
    if (n < 0) {
      if (errno == EINTR) continue;
      return Status::FromErrno(errno, "sending to saild");
    }
    off += static_cast<size_t>(n);
  }
  return Status::Ok();
}

Status Connection::Send(std::string_view cmd, const nlohmann::json& args, std::string_view payload) {
  return SendRaw(protocol::EncodeRequest(cmd, args, std::nullopt, payload));
}

StatusOr<protocol::Reply> Connection::Receive() {
  for (;;) {
    protocol::WireError err;
    if (auto frame = decoder_.Next(&err)) {
      if (!greeting_.protocol) {
        auto g = protocol::ParseGreeting(frame->header, &err);
        if (!g) return Status::Unsupported(DescribeError(err));
        greeting_ = *g;
        protocol::Reply r;
        r.ok = true;
        r.is_event = true;
        r.event = "greeting";
        return r;
      }
      auto reply = protocol::ParseReply(std::move(*frame), &err);
      if (!reply) return Status::Corruption("malformed reply from saild: " + DescribeError(err));
      return std::move(*reply);
    }
    if (decoder_.failed()) return Status::Corruption("malformed frame from saild: " + DescribeError(err));
    char buf[65536];
    const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
    if (n < 0) {
      if (errno == EINTR) continue;
      return Status::FromErrno(errno, "reading from saild");
    }
    if (n == 0) return Status::IOError("saild closed the connection");
    decoder_.Append(buf, static_cast<size_t>(n));
  }
}

StatusOr<protocol::Reply> Connection::Call(std::string_view cmd, const nlohmann::json& args,
                                          std::string_view payload) {
  SAIL_RETURN_IF_ERROR(Send(cmd, args, payload));
  for (;;) {
    auto r = Receive();
    if (!r.ok() || !r->is_event) return r;
  }
}

}  // namespace sail::client
