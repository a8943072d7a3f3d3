// `cmake --install` and the Debian package (CMakeLists.txt's install rules and CPack): what a user
// gets is a `flexistickers` that serves its own installed web client and OpenAPI document, and
// reads and writes images with its own installed modules (lib/flexistickers), all found relative
// to the executable, wherever the prefix is.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <thread>

namespace flexi::cli_test {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

std::string readText(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

/// `command` through the shell, stdout and stderr into `out`; the exit status.
int shell(const std::string& command, std::string* out = nullptr) {
  FILE* pipe = ::popen(("timeout -k 5 300 " + command + " 2>&1").c_str(), "r");
  if (!pipe) return -1;
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, pipe)) > 0)
    if (out) out->append(buf, n);
  const int status = ::pclose(pipe);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string quote(const fs::path& p) { return "'" + p.string() + "'"; }

class TempDir {
 public:
  TempDir() {
    std::string pattern = (fs::temp_directory_path() / "flexi_install_XXXXXX").string();
    if (!::mkdtemp(pattern.data())) throw std::runtime_error("mkdtemp");
    path_ = pattern;
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

/// `exe serve` on an ephemeral port: its stderr (the "serving on" line) through a pipe. Killed by
/// the destructor.
class Serve {
 public:
  Serve(const fs::path& exe, const fs::path& data) {
    int fds[2];
    if (::pipe(fds) != 0) throw std::runtime_error("pipe");
    pid_ = ::fork();
    if (pid_ == 0) {
      ::dup2(fds[1], 2);
      ::close(fds[0]);
      const std::string d = data.string();
      ::execl(exe.c_str(), exe.c_str(), "serve", "--host", "127.0.0.1", "--port", "0", "--no-demo", "--data",
              d.c_str(), "--renderer", "cpu", static_cast<char*>(nullptr));
      ::_exit(127);
    }
    ::close(fds[1]);
    fd_ = fds[0];
  }
  ~Serve() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
    if (fd_ >= 0) ::close(fd_);
  }
  /// The first stderr line containing "serving on", within 30 s.
  std::optional<std::string> servingLine() {
    const auto end = std::chrono::steady_clock::now() + 30s;
    while (std::chrono::steady_clock::now() < end) {
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, 100) <= 0) continue;
      char buf[1024];
      const ssize_t n = ::read(fd_, buf, sizeof buf);
      if (n <= 0) break;
      text_.append(buf, static_cast<size_t>(n));
      const size_t at = text_.find("serving on http://127.0.0.1:");
      if (at != std::string::npos && text_.find('\n', at) != std::string::npos)
        return text_.substr(at, text_.find('\n', at) - at);
    }
    return std::nullopt;
  }
  const std::string& stderrText() const { return text_; }

 private:
  pid_t pid_ = -1;
  int fd_ = -1;
  std::string text_;
};

/// The body of GET `target` (the status in *status), "" on a transport failure.
std::string httpGet(int port, const std::string& target, int* status) {
  *status = 0;
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(static_cast<uint16_t>(port));
  ::inet_pton(AF_INET, "127.0.0.1", &to.sin_addr);
  timeval tv{10, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&to), sizeof to) != 0) {
    ::close(fd);
    return {};
  }
  const std::string req = "GET " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n";
  (void)!::send(fd, req.data(), req.size(), MSG_NOSIGNAL);
  std::string reply;
  char buf[65536];
  ssize_t n;
  while ((n = ::recv(fd, buf, sizeof buf, 0)) > 0) reply.append(buf, static_cast<size_t>(n));
  ::close(fd);
  if (reply.rfind("HTTP/1.1 ", 0) != 0) return {};
  *status = std::atoi(reply.substr(9, 3).c_str());
  const size_t body = reply.find("\r\n\r\n");
  return body == std::string::npos ? std::string() : reply.substr(body + 4);
}

/// Serves from an installed tree (`prefix`/bin/flexistickers) and checks that the page and the
/// OpenAPI document are the installed copies, not the build tree's.
void expectServesItsOwnFiles(const fs::path& prefix, const fs::path& data) {
  const fs::path share = prefix / "share" / "flexistickers";
  // A marker only the installed copy has: the build tree's page would not show it.
  {
    std::ofstream index(share / "web" / "index.html", std::ios::app);
    index << "\n<!-- the installed copy -->\n";
  }
  Serve serve(prefix / "bin" / "flexistickers", data);
  const auto line = serve.servingLine();
  ASSERT_TRUE(line) << serve.stderrText();
  EXPECT_NE(line->find("web " + (share / "web").string()), std::string::npos) << *line;
  const int port = std::atoi(line->substr(std::string("serving on http://127.0.0.1:").size()).c_str());
  int status = 0;
  const std::string page = httpGet(port, "/", &status);
  EXPECT_EQ(status, 200);
  EXPECT_NE(page.find("<!-- the installed copy -->"), std::string::npos) << page.substr(0, 300);
  const std::string openapi = httpGet(port, "/v1/openapi.json", &status);
  EXPECT_EQ(status, 200);
  EXPECT_EQ(openapi, readText(share / "protocol" / "openapi.json"));
  EXPECT_EQ(httpGet(port, "/healthz", &status), "ok\n");
}

/// The first regular file named `name` under `root`, or an empty path.
fs::path findFile(const fs::path& root, const std::string& name) {
  std::error_code ec;
  for (fs::recursive_directory_iterator it(root, ec), end; !ec && it != end; it.increment(ec))
    if (it->is_regular_file() && it->path().filename() == name) return it->path();
  return {};
}

/// The installed `prefix`/bin/flexistickers writes the demo case (PNG encoding) and paints it
/// (reading the photo) through the image module installed under `prefix`, not the build tree's.
void expectImagesWorkWithItsOwnModules(const fs::path& prefix, const fs::path& scratch) {
  const fs::path module = findFile(prefix, "libflexi_image_oiio.so");
  ASSERT_FALSE(module.empty()) << "libflexi_image_oiio.so not installed under " << prefix;
  EXPECT_EQ(module.parent_path().filename(), "flexistickers") << module;
  const fs::path exe = prefix / "bin" / "flexistickers";
  const fs::path demo = scratch / "demo";
  const fs::path trace = scratch / "trace";
  fs::create_directories(trace);
  std::string out;
  ASSERT_EQ(shell("env LD_DEBUG=files LD_DEBUG_OUTPUT=" + quote(trace / "ld") + " " + quote(exe) + " demo --out " +
                      quote(demo),
                  &out),
            0)
      << out;
  ASSERT_TRUE(fs::is_regular_file(demo / "photo.png"));
  ASSERT_EQ(shell(quote(exe) + " texture --quiet --renderer cpu --atlas-size 256 --mesh " + quote(demo / "model.obj") +
                      " --image " + quote(demo / "photo.png") + " --constraints " + quote(demo / "constraints.json") +
                      " --out " + quote(scratch / "model.glb"),
                  &out),
            0)
      << out;
  std::string loaded;
  for (const auto& e : fs::directory_iterator(trace)) loaded += readText(e.path());
  EXPECT_NE(loaded.find("file=" + fs::weakly_canonical(module).string() + " "), std::string::npos)
      << "the installed module was not the one loaded:\n"
      << loaded.substr(0, 4000);
  EXPECT_EQ(loaded.find(std::string(FLEXI_BUILD_DIR) + "/lib/"), std::string::npos) << "a build-tree module was loaded";
}

bool webClientBuilt() { return fs::exists(fs::path(FLEXI_SOURCE_DIR) / "web_client" / "dist" / "index.html"); }

TEST(Install, CmakeInstallGivesAServerThatServesItsOwnFiles) {
  if (!webClientBuilt()) GTEST_SKIP() << "web_client/dist is not built (npm run --prefix web_client build)";
  const TempDir dir;
  const fs::path prefix = dir.path() / "prefix with space";
  std::string out;
  ASSERT_EQ(shell(std::string(FLEXI_CMAKE_COMMAND) + " --install " + quote(FLEXI_BUILD_DIR) + " --prefix " +
                      quote(prefix),
                  &out),
            0)
      << out;
  EXPECT_TRUE(fs::is_regular_file(prefix / "bin" / "flexistickers")) << out;
  const fs::path share = prefix / "share" / "flexistickers";
  EXPECT_TRUE(fs::is_regular_file(share / "web" / "index.html"));
  EXPECT_TRUE(fs::is_directory(share / "web" / "vendor") || fs::is_directory(share / "web" / "src"));
  EXPECT_EQ(readText(share / "protocol" / "openapi.json"),
            readText(fs::path(FLEXI_SOURCE_DIR) / "protocol" / "openapi.json"));
  EXPECT_TRUE(fs::is_regular_file(share / "protocol" / "schemas" / "edit.schema.json"));
  EXPECT_TRUE(fs::is_regular_file(share / "protocol" / "README.md"));
  expectServesItsOwnFiles(prefix, dir.path() / "data");
  expectImagesWorkWithItsOwnModules(prefix, dir.path() / "images");
}

TEST(Install, DebianPackageHoldsTheInstallAndItsRuntimeDependencies) {
  if (!webClientBuilt()) GTEST_SKIP() << "web_client/dist is not built (npm run --prefix web_client build)";
  if (shell("which dpkg-deb dpkg-shlibdeps") != 0) GTEST_SKIP() << "dpkg-deb / dpkg-shlibdeps not installed";
  const TempDir dir;
  std::string out;
  ASSERT_EQ(shell(std::string(FLEXI_CPACK_COMMAND) + " --config " + quote(fs::path(FLEXI_BUILD_DIR) / "CPackConfig.cmake") +
                      " -G DEB -B " + quote(dir.path() / "pkg"),
                  &out),
            0)
      << out;
  fs::path deb;
  for (const auto& e : fs::directory_iterator(dir.path() / "pkg"))
    if (e.path().extension() == ".deb") deb = e.path();
  ASSERT_FALSE(deb.empty()) << out;
  std::string depends;
  ASSERT_EQ(shell("dpkg-deb -f " + quote(deb) + " Depends", &depends), 0) << depends;
  // From the executable's shared libraries (dpkg-shlibdeps), not a hand-kept list.
  for (const char* lib : {"libopenimageio", "libsqlite3", "libc6", "libstdc++6"})
    EXPECT_NE(depends.find(lib), std::string::npos) << lib << " missing from Depends: " << depends;
  std::string contents;
  ASSERT_EQ(shell("dpkg-deb -c " + quote(deb), &contents), 0);
  for (const char* file : {"./usr/bin/flexistickers", "./usr/share/flexistickers/web/index.html",
                           "./usr/share/flexistickers/protocol/openapi.json", "/flexistickers/libflexi_image_oiio.so"})
    EXPECT_NE(contents.find(file), std::string::npos) << file << " not in the package:\n" << contents.substr(0, 2000);
  // Unpacked (dpkg -i without touching this machine's /usr): the tree serves its own files.
  const fs::path root = dir.path() / "root";
  ASSERT_EQ(shell("dpkg-deb -x " + quote(deb) + " " + quote(root), &out), 0) << out;
  expectServesItsOwnFiles(root / "usr", dir.path() / "data");
  expectImagesWorkWithItsOwnModules(root / "usr", dir.path() / "images");
}

}  // namespace
}  // namespace flexi::cli_test
