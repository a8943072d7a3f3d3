#pragma once
// kill -9 harness of the store crash tests: a forked child does the work and reports each
// acknowledgement (a uint64) through a pipe; the parent SIGKILLs it after some of them and returns
// every acknowledgement the child managed to send. Shared by the SQLite and PostgreSQL crash tests.

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace flexi::server::testing {

inline bool writeAll(int fd, const void* data, std::size_t n) {
  const char* p = static_cast<const char*>(data);
  while (n > 0) {
    const ssize_t w = ::write(fd, p, n);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) return false;
    p += w;
    n -= static_cast<std::size_t>(w);
  }
  return true;
}

/// Reads one uint64; false at end of file.
inline bool readValue(int fd, std::uint64_t* value) {
  char* p = reinterpret_cast<char*>(value);
  std::size_t got = 0;
  while (got < sizeof(*value)) {
    const ssize_t r = ::read(fd, p + got, sizeof(*value) - got);
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) return false;
    got += static_cast<std::size_t>(r);
  }
  return true;
}

/// Forks a child that runs `work(write_fd)` and _exits with its result; the parent reads
/// acknowledgements until `kill_after` of them arrived, SIGKILLs the child, then drains what the
/// child had already written (those were acknowledged too). Returns every acknowledged value.
template <typename Work>
std::vector<std::uint64_t> runAndKill(std::size_t kill_after, Work work) {
  int fds[2];
  if (::pipe(fds) != 0) {
    ADD_FAILURE() << "pipe failed";
    return {};
  }
  const pid_t pid = ::fork();
  if (pid < 0) {
    ADD_FAILURE() << "fork failed";
    return {};
  }
  if (pid == 0) {  // child: no gtest, no exit handlers
    ::close(fds[0]);
    ::_exit(work(fds[1]));
  }
  ::close(fds[1]);
  std::vector<std::uint64_t> acked;
  std::uint64_t v = 0;
  while (acked.size() < kill_after && readValue(fds[0], &v)) acked.push_back(v);
  ::kill(pid, SIGKILL);
  while (readValue(fds[0], &v)) acked.push_back(v);  // EOF once the child is gone
  ::close(fds[0]);
  int wstatus = 0;
  ::waitpid(pid, &wstatus, 0);
  EXPECT_TRUE(WIFSIGNALED(wstatus) && WTERMSIG(wstatus) == SIGKILL)
      << "the child ended on its own (exit code " << (WIFEXITED(wstatus) ? WEXITSTATUS(wstatus) : -1) << ") after "
      << acked.size() << " acknowledgements";
  return acked;
}

}  // namespace flexi::server::testing
