#pragma once
// Status / Expected<T>: how the engine reports bad input. Exceptions are reserved for broken
// invariants (FLEXI_ASSERT); anything a user can get wrong comes back as a Status.

#include <stdexcept>
#include <string>
#include <utility>
#include <variant>

namespace flexi {

enum class StatusCode {
  kOk = 0,
  kInvalidArgument,     // a value is out of its documented domain (NaN, bad index, bad option)
  kParseError,          // a file or document is malformed
  kIoError,             // a file could not be opened, read or written
  kFailedPrecondition,  // the input is well-formed but cannot be used (too few constraints, ...)
  kResourceExhausted,   // a configured limit was exceeded
  kUnimplemented,       // a valid feature this build does not support
  kNotFound,            // a named thing (session, asset, ...) does not exist
  kStorageFull,         // the storage has no room left (a full disk or quota); retry when it has
  kUnavailable,         // something this depends on is down or refuses writes for now (a read-only
                        // data directory, a lost database connection); retry later
};

/// Human-readable name of a status code ("invalid argument", ...).
const char* toString(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}
  static Status ok() { return {}; }

  bool isOk() const { return code_ == StatusCode::kOk; }
  explicit operator bool() const { return isOk(); }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  /// "<code name>: <message>"
  std::string toString() const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

inline Status invalidArgument(std::string msg) { return {StatusCode::kInvalidArgument, std::move(msg)}; }
inline Status parseError(std::string msg) { return {StatusCode::kParseError, std::move(msg)}; }
inline Status ioError(std::string msg) { return {StatusCode::kIoError, std::move(msg)}; }
inline Status failedPrecondition(std::string msg) { return {StatusCode::kFailedPrecondition, std::move(msg)}; }
inline Status resourceExhausted(std::string msg) { return {StatusCode::kResourceExhausted, std::move(msg)}; }
inline Status unimplemented(std::string msg) { return {StatusCode::kUnimplemented, std::move(msg)}; }
inline Status notFound(std::string msg) { return {StatusCode::kNotFound, std::move(msg)}; }
inline Status storageFull(std::string msg) { return {StatusCode::kStorageFull, std::move(msg)}; }
inline Status unavailable(std::string msg) { return {StatusCode::kUnavailable, std::move(msg)}; }

/// Thrown only for broken internal invariants (a bug), never for bad user input.
class InvariantError : public std::logic_error {
 public:
  using std::logic_error::logic_error;
};

[[noreturn]] void assertionFailed(const char* expr, const char* file, int line, const std::string& msg);

/// A value or the Status that explains why there is none.
template <typename T>
class [[nodiscard]] Expected {
 public:
  Expected(T value) : data_(std::move(value)) {}        // NOLINT(google-explicit-constructor)
  Expected(Status status) : data_(std::move(status)) {  // NOLINT(google-explicit-constructor)
    if (std::get<Status>(data_).isOk())
      assertionFailed("!status.isOk()", __FILE__, __LINE__, "Expected built from OK status");
  }

  bool hasValue() const { return data_.index() == 0; }
  explicit operator bool() const { return hasValue(); }

  const Status& status() const {
    static const Status kOk;
    return hasValue() ? kOk : std::get<Status>(data_);
  }
  T& value() & {
    check();
    return std::get<T>(data_);
  }
  const T& value() const& {
    check();
    return std::get<T>(data_);
  }
  T&& value() && {
    check();
    return std::get<T>(std::move(data_));
  }
  /// The value, or `fallback` when there is none.
  T value_or(T fallback) const& { return hasValue() ? std::get<T>(data_) : std::move(fallback); }
  T value_or(T fallback) && { return hasValue() ? std::get<T>(std::move(data_)) : std::move(fallback); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }

 private:
  void check() const {
    if (!hasValue()) assertionFailed("hasValue()", __FILE__, __LINE__, std::get<Status>(data_).toString());
  }
  std::variant<T, Status> data_;
};

}  // namespace flexi

/// Throws flexi::InvariantError with file and line when `cond` is false. For bugs only.
#define FLEXI_ASSERT(cond, msg)                                            \
  do {                                                                     \
    if (!(cond)) ::flexi::assertionFailed(#cond, __FILE__, __LINE__, msg); \
  } while (0)

#define FLEXI_CONCAT_INNER(a, b) a##b
#define FLEXI_CONCAT(a, b) FLEXI_CONCAT_INNER(a, b)

/// Returns the Status of `expr` from the enclosing function when it is not OK.
#define FLEXI_RETURN_IF_ERROR(expr)                  \
  do {                                               \
    ::flexi::Status flexi_status_ = (expr);          \
    if (!flexi_status_.isOk()) return flexi_status_; \
  } while (0)

/// `FLEXI_ASSIGN_OR_RETURN(auto x, makeX());` — unwraps an Expected or returns its Status.
#define FLEXI_ASSIGN_OR_RETURN(lhs, expr) \
  FLEXI_ASSIGN_OR_RETURN_IMPL(FLEXI_CONCAT(flexi_expected_, __LINE__), lhs, expr)
#define FLEXI_ASSIGN_OR_RETURN_IMPL(tmp, lhs, expr) \
  auto tmp = (expr);                                \
  if (!tmp.hasValue()) return tmp.status();         \
  lhs = std::move(tmp).value()
