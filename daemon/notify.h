// systemd notification (Type=notify): READY=1 once listening, STATUS=...,
// WATCHDOG=1 while the tick loop is alive, STOPPING=1 at shutdown. Without
// libsystemd at build time (or outside systemd) every call is a no-op.
//
// Thread-safety: the functions are thread-safe (sd_notify is).
#ifndef SAIL_DAEMON_NOTIFY_H_
#define SAIL_DAEMON_NOTIFY_H_

#include <chrono>
#include <optional>
#include <string>

namespace sail::daemon {

void NotifyReady(const std::string& status);
void NotifyStatus(const std::string& status);
void NotifyStopping();
void NotifyWatchdog();
// The watchdog period systemd asked for (WatchdogSec=), if any.
std::optional<std::chrono::microseconds> WatchdogInterval();

}  // namespace sail::daemon

#endif  // SAIL_DAEMON_NOTIFY_H_
