// sail::Status and sail::StatusOr<T>: the error model of the lower layers
// (util, audio, engine, storage). No exceptions cross a layer boundary; the
// protocol layer translates a Status into a wire error in one place
// (protocol/wire_error.h).
//
// Thread-safety: values; safe to copy and move between threads.
#ifndef SAIL_UTIL_STATUS_H_
#define SAIL_UTIL_STATUS_H_

#include <cassert>
#include <string>
#include <string_view>
#include <utility>
#include <variant>

namespace sail {

// These numbers appear in logs and on the wire (as names); do not renumber.
enum class StatusCode : int {
  kOk = 0,
  kInvalidArgument = 1,   // the caller passed something malformed
  kNotFound = 2,          // a named file, snapshot, key... does not exist
  kCorruption = 3,        // stored data failed a checksum or a format check
  kIOError = 4,           // the OS refused a read/write/fsync/rename/mmap
  kNoSpace = 5,           // ENOSPC / EDQUOT
  kUnsupported = 6,       // a valid request we cannot serve (format version...)
  kFailedPrecondition = 7,// the object is not in a state to do this
  kOutOfRange = 8,        // a value outside its documented range
  kInternal = 9,          // a bug: an invariant was violated
};

std::string_view StatusCodeName(StatusCode code) noexcept;

class [[nodiscard]] Status {
 public:
  Status() noexcept = default;  // OK
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

  static Status Ok() noexcept { return Status(); }
  static Status InvalidArgument(std::string m) { return {StatusCode::kInvalidArgument, std::move(m)}; }
  static Status NotFound(std::string m) { return {StatusCode::kNotFound, std::move(m)}; }
  static Status Corruption(std::string m) { return {StatusCode::kCorruption, std::move(m)}; }
  static Status IOError(std::string m) { return {StatusCode::kIOError, std::move(m)}; }
  static Status NoSpace(std::string m) { return {StatusCode::kNoSpace, std::move(m)}; }
  static Status Unsupported(std::string m) { return {StatusCode::kUnsupported, std::move(m)}; }
  static Status FailedPrecondition(std::string m) { return {StatusCode::kFailedPrecondition, std::move(m)}; }
  static Status OutOfRange(std::string m) { return {StatusCode::kOutOfRange, std::move(m)}; }
  static Status Internal(std::string m) { return {StatusCode::kInternal, std::move(m)}; }
  // Maps an errno value to kNoSpace / kNotFound / kIOError with "context: strerror".
  static Status FromErrno(int err, std::string_view context);

  bool ok() const noexcept { return code_ == StatusCode::kOk; }
  StatusCode code() const noexcept { return code_; }
  const std::string& message() const noexcept { return message_; }
  // "Corruption: node arena: bad checksum at record 12" (or "OK").
  std::string ToString() const;
  // Returns a copy whose message is prefixed with "context: ".
  Status WithContext(std::string_view context) const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

// Either a value or a non-OK Status. REQUIRES: never constructed from an OK Status.
template <class T>
class [[nodiscard]] StatusOr {
 public:
  StatusOr(Status s) : v_(std::move(s)) { assert(!std::get<Status>(v_).ok()); }  // NOLINT
  StatusOr(T value) : v_(std::move(value)) {}                                     // NOLINT

  bool ok() const noexcept { return v_.index() == 1; }
  const Status& status() const& {
    static const Status kOk;
    return ok() ? kOk : std::get<Status>(v_);
  }
  // REQUIRES: ok().
  T& value() & { assert(ok()); return std::get<T>(v_); }
  const T& value() const& { assert(ok()); return std::get<T>(v_); }
  T&& value() && { assert(ok()); return std::get<T>(std::move(v_)); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }

 private:
  std::variant<Status, T> v_;
};

}  // namespace sail

#define SAIL_STATUS_CONCAT_INNER(a, b) a##b
#define SAIL_STATUS_CONCAT(a, b) SAIL_STATUS_CONCAT_INNER(a, b)

#define SAIL_RETURN_IF_ERROR(expr)              \
  do {                                          \
    ::sail::Status sail_status_ = (expr);       \
    if (!sail_status_.ok()) return sail_status_; \
  } while (0)

#define SAIL_ASSIGN_OR_RETURN_IMPL(tmp, lhs, expr) \
  auto tmp = (expr);                               \
  if (!tmp.ok()) return tmp.status();              \
  lhs = std::move(tmp).value()

#define SAIL_ASSIGN_OR_RETURN(lhs, expr) \
  SAIL_ASSIGN_OR_RETURN_IMPL(SAIL_STATUS_CONCAT(sail_statusor_, __LINE__), lhs, expr)

#endif  // SAIL_UTIL_STATUS_H_
