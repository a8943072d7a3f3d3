#pragma once
// runWithMemoryCap: runs a read in a forked child under an address-space limit, for the tests of
// hostile inputs (core/io and core/image) that must show a read refuses a lying file without a big
// allocation, and without timing.

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <fstream>
#include <functional>
#include <string>

#include "core/common/status.h"

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define FLEXI_TEST_SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || __has_feature(memory_sanitizer)
#define FLEXI_TEST_SANITIZED 1
#endif
#endif

namespace flexi::test {

/// What a function run by runWithMemoryCap returned, or how its process ended.
struct CappedRun {
  bool exited = false;  // the child returned normally (no crash, no uncaught exception)
  std::string how;      // otherwise: why not, for the failure message
  StatusCode code = StatusCode::kOk;
  std::string message;
  Status status() const { return Status(code, message); }
};

/// Runs `run` in a forked child process whose address space may grow by at most `headroom_bytes`
/// beyond what this process has mapped now (RLIMIT_AS), and returns its Status. Proves "no big
/// allocation" without timing: a reader that allocates anything near a hostile file's claimed
/// size gets std::bad_alloc there (readMesh* report it as "out of memory"), not the refusal the
/// test expects, and the machine's memory is never at risk even before a fix. Under a sanitizer
/// (which maps terabytes of shadow memory and aborts on a failed allocation) no cap is set: the
/// read still runs in the child and its Status is still checked.
inline CappedRun runWithMemoryCap(const std::function<Status()>& run, uint64_t headroom_bytes = uint64_t{1} << 30) {
  uint64_t mapped_kb = 0;  // VmSize: everything mapped, shared libraries and thread stacks included
  std::ifstream proc("/proc/self/status");
  for (std::string line; std::getline(proc, line);)
    if (line.rfind("VmSize:", 0) == 0) mapped_kb = std::stoull(line.substr(7));
  CappedRun result;
  if (mapped_kb == 0) {
    result.how = "cannot read VmSize from /proc/self/status";
    return result;
  }
  int fds[2];
  if (::pipe(fds) != 0) {
    result.how = "pipe failed";
    return result;
  }
  std::fflush(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::close(fds[0]);
    const rlimit limit{mapped_kb * 1024 + headroom_bytes, mapped_kb * 1024 + headroom_bytes};
    int code = -1;
    std::string message;
#ifdef FLEXI_TEST_SANITIZED
    const bool capped = true;
    (void)limit;
#else
    const bool capped = ::setrlimit(RLIMIT_AS, &limit) == 0;
#endif
    if (capped) {
      const Status s = run();
      code = static_cast<int>(s.code());
      message = s.message();
    }
    const std::string out = std::to_string(code) + "\n" + message;
    for (size_t done = 0; done < out.size();) {
      const ssize_t n = ::write(fds[1], out.data() + done, out.size() - done);
      if (n <= 0) break;
      done += static_cast<size_t>(n);
    }
    ::_exit(code < 0 ? 3 : 0);  // no atexit handlers, no gtest teardown in the child
  }
  ::close(fds[1]);
  std::string out;
  char buffer[4096];
  for (ssize_t n; (n = ::read(fds[0], buffer, sizeof buffer)) > 0;) out.append(buffer, static_cast<size_t>(n));
  ::close(fds[0]);
  int wstatus = 0;
  if (pid < 0 || ::waitpid(pid, &wstatus, 0) != pid) {
    result.how = "fork or waitpid failed";
    return result;
  }
  if (!WIFEXITED(wstatus) || WEXITSTATUS(wstatus) != 0) {
    result.how = WIFSIGNALED(wstatus) ? "killed by signal " + std::to_string(WTERMSIG(wstatus))
                                      : "exited with status " + std::to_string(WEXITSTATUS(wstatus));
    return result;
  }
  const size_t newline = out.find('\n');
  result.exited = true;
  result.code = static_cast<StatusCode>(std::stoi(out.substr(0, newline)));
  result.message = newline == std::string::npos ? std::string() : out.substr(newline + 1);
  return result;
}

}  // namespace flexi::test
