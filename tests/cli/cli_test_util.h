#pragma once
// Runs the `flexistickers` executable for the end-to-end CLI tests: exit code and stderr.

#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace flexi::cli_test {

struct CliRun {
  int exit_code = -1;
  std::string stderr_text;
};

/// `flexistickers ARGS`, stdout discarded, stderr captured.
inline CliRun runCli(const std::string& args) {
  namespace fs = std::filesystem;
  const fs::path err = fs::temp_directory_path() / ("flexi_cli_stderr_" + std::to_string(::getpid()));
  const std::string cmd = std::string(FLEXI_CLI_PATH) + " " + args + " 2>" + err.string() + " >/dev/null";
  const int status = std::system(cmd.c_str());
  CliRun r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream in(err);
  std::ostringstream ss;
  ss << in.rdbuf();
  r.stderr_text = ss.str();
  fs::remove(err);
  return r;
}

}  // namespace flexi::cli_test
