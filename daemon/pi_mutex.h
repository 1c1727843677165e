// PiMutex: a mutex with priority inheritance (PTHREAD_PRIO_INHERIT), for
// locks that the SCHED_FIFO tick thread shares with normal threads. With a
// plain mutex, a normal thread preempted while holding it (on a busy CPU)
// keeps the tick thread waiting for as long as the scheduler leaves it off
// the CPU; with inheritance the holder runs at the waiter's priority until
// it unlocks. Meets BasicLockable/Lockable (std::lock_guard, std::unique_lock).
#ifndef SAIL_DAEMON_PI_MUTEX_H_
#define SAIL_DAEMON_PI_MUTEX_H_

#include <pthread.h>

namespace sail::daemon {

class PiMutex {
 public:
  PiMutex() noexcept {
    pthread_mutexattr_t a;
    pthread_mutexattr_init(&a);
    // Best effort: without PI support it stays a normal mutex.
    pthread_mutexattr_setprotocol(&a, PTHREAD_PRIO_INHERIT);
    pthread_mutex_init(&m_, &a);
    pthread_mutexattr_destroy(&a);
  }
  ~PiMutex() { pthread_mutex_destroy(&m_); }
  PiMutex(const PiMutex&) = delete;
  PiMutex& operator=(const PiMutex&) = delete;
  void lock() noexcept { pthread_mutex_lock(&m_); }
  void unlock() noexcept { pthread_mutex_unlock(&m_); }
  bool try_lock() noexcept { return pthread_mutex_trylock(&m_) == 0; }

 private:
  pthread_mutex_t m_;
};

}  // namespace sail::daemon

#endif  // SAIL_DAEMON_PI_MUTEX_H_
