#include "daemon/server.h"

#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <filesystem>
#include <vector>

#include <spdlog/spdlog.h>

#include "daemon/handlers.h"
#include "daemon/session.h"

namespace sail::daemon {

namespace asio = boost::asio;
using local = asio::local::stream_protocol;

bool ConstantTimeEquals(std::string_view a, std::string_view b) noexcept {
  // Runs over `a` (the presented token) whatever b's length; b is indexed
  // modulo its length so no access is out of range and no branch depends on
  // the secret's bytes.
  unsigned diff = static_cast<unsigned>(a.size() ^ b.size());
  if (b.empty()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    diff |= static_cast<unsigned char>(a[i]) ^ static_cast<unsigned char>(b[i % b.size()]);
  }
  return diff == 0;
}

Server::Server(asio::io_context& io, TickLoop& loop, ServerOptions options)
    : io_(io), loop_(loop), options_(std::move(options)) {
  greeting_.protocol = protocol::kProtocolVersion;
  greeting_.server_version = options_.version;
  greeting_.clock = ClockName(loop_.config().clock);
  greeting_.effectors = loop_.effectors();
  greeting_.auth_required = false;
  loop_.set_on_tick([this] { NotifyTick(); });
}

Server::~Server() {
  background_.join();
}

bool Server::TokenMatches(std::string_view presented) const noexcept {
  return ConstantTimeEquals(presented, options_.token);
}

Status Server::Listen() {
  namespace fs = std::filesystem;
  // Every option is checked before anything listens: a daemon that will refuse
  // to start must never be reachable, not even for a moment.
  asio::ip::address tcp_addr;
  if (options_.tcp_port) {
    if (options_.token.empty()) return Status::InvalidArgument("--tcp needs a non-empty --token-file");
    boost::system::error_code addr_ec;
    tcp_addr = asio::ip::make_address(options_.tcp_host, addr_ec);
    if (addr_ec || !tcp_addr.is_loopback()) {
      return Status::InvalidArgument("--tcp must be a loopback address (127.0.0.1 or ::1), got " +
                                     options_.tcp_host);
    }
  }
  const fs::path path(options_.socket_path);
  if (path.empty()) return Status::InvalidArgument("no socket path");
  if (options_.socket_path.size() >= sizeof(sockaddr_un{}.sun_path)) {
    return Status::InvalidArgument("socket path is too long for a Unix socket (" +
                                   std::to_string(options_.socket_path.size()) + " bytes): " +
                                   options_.socket_path);
  }
  const fs::path dir = path.has_parent_path() ? path.parent_path() : fs::path(".");
  struct stat st {};
  if (::stat(dir.c_str(), &st) != 0) return Status::FromErrno(errno, "socket directory " + dir.string());
  if (!S_ISDIR(st.st_mode)) return Status::InvalidArgument("not a directory: " + dir.string());
  if (st.st_uid != ::geteuid() || (st.st_mode & 077) != 0) {
    char mode[8];
    std::snprintf(mode, sizeof mode, "%04o", static_cast<unsigned>(st.st_mode & 07777));
    return Status::FailedPrecondition("socket directory " + dir.string() + " (mode " + mode +
                                      ") must be owned by this user and closed to others (chmod 700)");
  }
  boost::system::error_code ec;
  if (fs::exists(fs::symlink_status(path))) {
    // A live daemon answers; a stale socket file from a crash does not.
    local::socket probe(io_);
    probe.connect(local::endpoint(options_.socket_path), ec);
    if (!ec) return Status::FailedPrecondition("another saild is listening on " + options_.socket_path);
    if (::unlink(options_.socket_path.c_str()) != 0) {
      return Status::FromErrno(errno, "removing stale socket " + options_.socket_path);
    }
  }
  unix_.emplace(io_);
  unix_->open(local(), ec);
  if (!ec) {
    // 0600 from birth: no window in which another user could connect.
    const mode_t old = ::umask(0177);
    unix_->bind(local::endpoint(options_.socket_path), ec);
    ::umask(old);
  }
  if (!ec) socket_created_ = true;
  if (!ec && ::chmod(options_.socket_path.c_str(), 0600) != 0) {
    return Status::FromErrno(errno, "chmod " + options_.socket_path);
  }
  if (!ec) unix_->listen(asio::socket_base::max_listen_connections, ec);
  if (ec) return Status::IOError("listening on " + options_.socket_path + ": " + ec.message());
  AcceptUnix();

  if (options_.tcp_port) {
    tcp_.emplace(io_);
    const asio::ip::tcp::endpoint ep(tcp_addr, *options_.tcp_port);
    tcp_->open(ep.protocol(), ec);
    if (!ec) tcp_->set_option(asio::socket_base::reuse_address(true), ec);
    if (!ec) tcp_->bind(ep, ec);
    if (!ec) tcp_->listen(asio::socket_base::max_listen_connections, ec);
    if (ec) {
      return Status::IOError("listening on " + options_.tcp_host + ":" + std::to_string(*options_.tcp_port) +
                             ": " + ec.message());
    }
    AcceptTcp();
  }
  return Status::Ok();
}

void Server::AcceptUnix() {
  unix_->async_accept([this](const boost::system::error_code& ec, local::socket s) {
    if (ec) {
      if (ec != asio::error::operation_aborted) {
        spdlog::warn("accept on {}: {}", options_.socket_path, ec.message());
        AcceptUnix();
      }
      return;
    }
    Adopt(asio::generic::stream_protocol::socket(std::move(s)), false, "unix");
    AcceptUnix();
  });
}

void Server::AcceptTcp() {
  tcp_->async_accept([this](const boost::system::error_code& ec, asio::ip::tcp::socket s) {
    if (ec) {
      if (ec != asio::error::operation_aborted) {
        spdlog::warn("tcp accept: {}", ec.message());
        AcceptTcp();
      }
      return;
    }
    boost::system::error_code e2;
    auto ep = s.remote_endpoint(e2);
    std::string peer = e2 ? "tcp" : "tcp " + ep.address().to_string() + ":" + std::to_string(ep.port());
    if (!e2 && !ep.address().is_loopback()) {
      spdlog::warn("refusing non-loopback TCP peer {}", peer);
      AcceptTcp();
      return;
    }
    Adopt(asio::generic::stream_protocol::socket(std::move(s)), true, std::move(peer));
    AcceptTcp();
  });
}

void Server::Adopt(asio::generic::stream_protocol::socket s, bool tcp, std::string peer) {
  const uint64_t id = next_id_++;
  auto session = std::make_shared<Session>(*this, std::move(s), tcp, id, std::move(peer));
  sessions_.emplace(id, session);
  session->Start();
}

void Server::Remove(Session* s) { sessions_.erase(s->id()); }

size_t Server::watcher_count() const {
  size_t n = 0;
  for (const auto& [id, s] : sessions_) n += s->watching() ? 1 : 0;
  return n;
}

void Server::NotifyTick() {
  if (!fanout_pending_.exchange(true)) asio::post(io_, [this] { FanOut(); });
}

void Server::FanOut() {
  fanout_pending_.store(false);
  std::vector<std::shared_ptr<Session>> watchers;
  uint64_t min_seq = UINT64_MAX;
  for (const auto& [id, s] : sessions_) {
    if (s->watching()) {
      watchers.push_back(s);
      min_seq = std::min(min_seq, s->watch_seq());
    }
  }
  if (watchers.empty()) return;
  const auto records = loop_.ring().Since(min_seq, 4096);
  for (const TelemetryRecord& r : records) {
    const std::string frame = protocol::EncodeEvent("tick", TelemetryJson(r));
    for (auto& w : watchers) {
      if (w->closed() || w->watch_seq() >= r.seq) continue;
      w->SendEvent(frame);
      w->set_watch_seq(r.seq);
    }
  }
}

void Server::CloseAll() {
  boost::system::error_code ec;
  if (unix_) unix_->close(ec);
  if (tcp_) tcp_->close(ec);
  std::vector<std::shared_ptr<Session>> all;
  for (auto& [id, s] : sessions_) all.push_back(s);
  for (auto& s : all) s->Close("daemon stopping");
  sessions_.clear();
  if (socket_created_) {
    ::unlink(options_.socket_path.c_str());
    socket_created_ = false;
  }
}

}  // namespace sail::daemon
