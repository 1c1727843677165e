// What the storage integration tests compare: a scripted input (one protocol
// request with its payload) and the daemon's (tick, state_hash) point.
#ifndef SAIL_TESTS_INTEGRATION_SESSION_POINT_H_
#define SAIL_TESTS_INTEGRATION_SESSION_POINT_H_

#include <cstdint>
#include <ostream>
#include <string>

#include <nlohmann/json.hpp>

#include "client/connection.h"

namespace sail::testing {

struct Step {
  std::string cmd;
  nlohmann::json args;
  std::string payload;
};

struct Point {
  uint64_t tick = 0;
  std::string hash;
  bool operator==(const Point& o) const { return tick == o.tick && hash == o.hash; }
};
inline std::ostream& operator<<(std::ostream& o, const Point& p) { return o << p.tick << "/" << p.hash; }

// status.tick and status.state_hash; an empty Point if status fails.
inline Point At(client::Connection& c) {
  auto r = c.Call("status");
  if (!r.ok() || !r->ok) return {};
  return {r->result["tick"].get<uint64_t>(), r->result["state_hash"].get<std::string>()};
}

}  // namespace sail::testing

#endif  // SAIL_TESTS_INTEGRATION_SESSION_POINT_H_
