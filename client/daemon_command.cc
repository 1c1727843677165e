#include "client/daemon_command.h"

#include <cstdio>

namespace sail::client {

int WithConnection(const Context& ctx, std::string_view name, const std::function<int(Connection&)>& fn) {
  auto addr = ResolveAddress(ctx.socket);
  if (!addr.ok()) return Fail(std::string(name) + ": " + addr.status().message());
  auto conn = Connection::Open(*addr);
  if (!conn.ok()) return Fail(std::string(name) + ": " + conn.status().message());
  return fn(**conn);
}

int CallAndReport(Connection& c, std::string_view name, std::string_view cmd, const nlohmann::json& args,
                  const std::function<int(const protocol::Reply&)>& on_ok, std::string_view payload) {
  auto r = c.Call(cmd, args, payload);
  if (!r.ok()) return Fail(std::string(name) + ": " + r.status().message());
  if (!r->ok) return Fail(std::string(name) + ": " + DescribeError(r->error));
  return on_ok(*r);
}

Status WriteFileAtomic(const std::string& path, std::string_view bytes) {
  const std::string tmp = path + ".tmp";
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) return Status::IOError("cannot write " + tmp);
  const bool ok = std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size();
  if (std::fclose(f) != 0 || !ok) {
    std::remove(tmp.c_str());
    return Status::IOError("write failed: " + tmp);
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    return Status::IOError("cannot rename " + tmp + " to " + path);
  }
  return Status::Ok();
}

int PrintJson(const nlohmann::json& j) {
  std::printf("%s\n", j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace).c_str());
  return std::fflush(stdout) == 0 ? kExitOk : Fail("cannot write to stdout");
}

}  // namespace sail::client
