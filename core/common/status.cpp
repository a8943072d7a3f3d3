#include "core/common/status.h"

#include <sstream>

namespace flexi {

const char* toString(StatusCode code) {
  switch (code) {
    case StatusCode::kOk:
      return "ok";
    case StatusCode::kInvalidArgument:
      return "invalid argument";
    case StatusCode::kParseError:
      return "parse error";
    case StatusCode::kIoError:
      return "I/O error";
    case StatusCode::kFailedPrecondition:
      return "failed precondition";
    case StatusCode::kResourceExhausted:
      return "resource exhausted";
    case StatusCode::kUnimplemented:
      return "unimplemented";
    case StatusCode::kNotFound:
      return "not found";
    case StatusCode::kStorageFull:
      return "storage full";
    case StatusCode::kUnavailable:
      return "unavailable";
  }
  return "unknown";
}

std::string Status::toString() const {
  if (isOk()) return "ok";
  return std::string(flexi::toString(code_)) + ": " + message_;
}

void assertionFailed(const char* expr, const char* file, int line, const std::string& msg) {
  std::ostringstream os;
  os << file << ":" << line << ": invariant violated: " << expr;
  if (!msg.empty()) os << " (" << msg << ")";
  throw InvariantError(os.str());
}

}  // namespace flexi
