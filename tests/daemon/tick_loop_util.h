// Synchronous helpers over TickLoop's asynchronous API, shared by the
// tick-loop tests: submit an input and wait for its result; read status.
#ifndef SAIL_TESTS_DAEMON_TICK_LOOP_UTIL_H_
#define SAIL_TESTS_DAEMON_TICK_LOOP_UTIL_H_

#include <future>
#include <memory>

#include <nlohmann/json.hpp>

#include "daemon/tick_loop.h"

namespace sail::daemon::testing {

inline InputResult SubmitAndWait(TickLoop& loop, Input in) {
  auto p = std::make_shared<std::promise<InputResult>>();
  auto f = p->get_future();
  in.done = [p](InputResult r) { p->set_value(std::move(r)); };
  loop.Submit(std::move(in));
  return f.get();
}

inline nlohmann::json StatusOf(TickLoop& loop) {
  auto p = std::make_shared<std::promise<nlohmann::json>>();
  auto f = p->get_future();
  loop.Query([p](const nlohmann::json& s) { p->set_value(s); });
  return f.get();
}

}  // namespace sail::daemon::testing

#endif  // SAIL_TESTS_DAEMON_TICK_LOOP_UTIL_H_
