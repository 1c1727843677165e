#include "daemon/notify.h"

#include <cstdint>

#if SAIL_HAVE_SYSTEMD
#include <systemd/sd-daemon.h>
#endif

namespace sail::daemon {

#if SAIL_HAVE_SYSTEMD
void NotifyReady(const std::string& status) { sd_notifyf(0, "READY=1\nSTATUS=%s", status.c_str()); }
void NotifyStatus(const std::string& status) { sd_notifyf(0, "STATUS=%s", status.c_str()); }
void NotifyStopping() { sd_notify(0, "STOPPING=1"); }
void NotifyWatchdog() { sd_notify(0, "WATCHDOG=1"); }
std::optional<std::chrono::microseconds> WatchdogInterval() {
  uint64_t usec = 0;
  if (sd_watchdog_enabled(0, &usec) > 0 && usec > 0) return std::chrono::microseconds(usec);
  return std::nullopt;
}
#else
void NotifyReady(const std::string&) {}
void NotifyStatus(const std::string&) {}
void NotifyStopping() {}
void NotifyWatchdog() {}
std::optional<std::chrono::microseconds> WatchdogInterval() { return std::nullopt; }
#endif

}  // namespace sail::daemon
