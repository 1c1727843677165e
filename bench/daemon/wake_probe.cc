// bench/daemon: wake_probe — how late does this machine wake a thread that
// does nothing but sleep on saild's 18.14 ms grid? A baseline for the
// realtime loop's deadline misses (docs/daemon.md "Where a tick's time goes"):
// no I/O, no locks, no work, so every late wake-up is the platform's (timer,
// scheduler, a hypervisor that deschedules the vCPU).
//
//   wake_probe [--seconds S] [--priority P] [--log FILE] [--spin]
//
// Sleeps with clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME) to each grid
// point (SCHED_FIFO P, default 9; 0 = normal) and prints the lateness
// p50/p99/p99.9/max and how many wake-ups were > 5 ms and > one period late.
// --log FILE writes "scheduled_us late_us" (CLOCK_MONOTONIC µs) for each
// wake-up > 10 ms late, to line up with saild's status.realtime.recent_misses
// (scheduled_us). --spin instead spins on clock_gettime for S seconds and
// reports the gaps (> 1 ms) in which the thread did not run: with SCHED_FIFO
// and nothing else on the CPU, those are interrupts or the hypervisor. (Keep
// S < 0.95 s with --spin: longer, the kernel's RT throttling adds its own gaps.)
#include <pthread.h>
#include <sched.h>
#include <time.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

namespace {

int64_t NowNs() {
  timespec t{};
  clock_gettime(CLOCK_MONOTONIC, &t);
  return static_cast<int64_t>(t.tv_sec) * 1'000'000'000 + t.tv_nsec;
}

timespec ToTimespec(int64_t ns) { return {static_cast<time_t>(ns / 1'000'000'000), static_cast<long>(ns % 1'000'000'000)}; }

}  // namespace

int main(int argc, char** argv) {
  double seconds = 60;
  int priority = 9;
  std::string log;
  bool spin = false;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--spin")) spin = true;
    else if (i + 1 < argc && !std::strcmp(argv[i], "--seconds")) seconds = std::atof(argv[++i]);
    else if (i + 1 < argc && !std::strcmp(argv[i], "--priority")) priority = std::atoi(argv[++i]);
    else if (i + 1 < argc && !std::strcmp(argv[i], "--log")) log = argv[++i];
  }
  if (priority > 0) {
    sched_param sp{};
    sp.sched_priority = priority;
    if (const int e = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp); e != 0) {
      std::fprintf(stderr, "wake_probe: SCHED_FIFO %d refused (%s); normal priority\n", priority, std::strerror(e));
    }
  }
  if (spin) {
    const int64_t start = NowNs(), end = start + static_cast<int64_t>(seconds * 1e9);
    int64_t prev = start, gaps = 0, gaps5 = 0, gaps18 = 0, max_gap = 0, lost = 0;
    while (prev < end) {
      const int64_t t = NowNs(), g = t - prev;
      if (g > 1'000'000) {
        ++gaps;
        lost += g;
      }
      gaps5 += g > 5'000'000;
      gaps18 += g > 18'140'589;
      max_gap = std::max(max_gap, g);
      prev = t;
    }
    std::printf("{\"spin_seconds\": %.2f, \"gaps_over_1ms\": %lld, \"over_5ms\": %lld, \"over_one_period\": %lld, "
                "\"max_gap_ms\": %.1f, \"lost_ms\": %.1f}\n",
                seconds, static_cast<long long>(gaps), static_cast<long long>(gaps5), static_cast<long long>(gaps18),
                static_cast<double>(max_gap) / 1e6, static_cast<double>(lost) / 1e6);
    return 0;
  }
  // The grid of saild's realtime clock: tick i at t0 + i * 200/11025 s.
  constexpr int64_t kPeriodNum = 200LL * 1'000'000'000, kRate = 11025;
  const auto n = static_cast<int64_t>(seconds * kRate / 200);
  std::FILE* f = log.empty() ? nullptr : std::fopen(log.c_str(), "w");
  std::vector<int64_t> late;
  late.reserve(static_cast<size_t>(std::max<int64_t>(n, 1)));
  const int64_t t0 = NowNs();
  for (int64_t i = 1; i <= n; ++i) {
    const int64_t due = t0 + i / kRate * kPeriodNum + i % kRate * kPeriodNum / kRate;
    const timespec ts = ToTimespec(due);
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);
    const int64_t l = NowNs() - due;
    late.push_back(l / 1000);
    if (f != nullptr && l > 10'000'000) std::fprintf(f, "%lld %lld\n", static_cast<long long>(due / 1000), static_cast<long long>(l / 1000));
  }
  if (f != nullptr) std::fclose(f);
  if (late.empty()) return 1;
  std::vector<int64_t> s = late;
  std::sort(s.begin(), s.end());
  const auto at = [&](double q) { return s[std::min(s.size() - 1, static_cast<size_t>(q * static_cast<double>(s.size())))]; };
  const auto over = [&](int64_t us) { return std::count_if(late.begin(), late.end(), [&](int64_t l) { return l > us; }); };
  std::printf("{\"seconds\": %.0f, \"wakeups\": %zu, \"late_us\": {\"p50\": %lld, \"p99\": %lld, \"p999\": %lld, \"max\": %lld}, "
              "\"over_5ms\": %lld, \"over_one_period\": %lld}\n",
              seconds, late.size(), static_cast<long long>(at(0.5)), static_cast<long long>(at(0.99)),
              static_cast<long long>(at(0.999)), static_cast<long long>(s.back()), static_cast<long long>(over(5000)),
              static_cast<long long>(over(18140)));
  return 0;
}
