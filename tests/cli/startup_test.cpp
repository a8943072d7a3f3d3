// What a `flexistickers` process loads (issue 15, "a binary that starts at once"): OpenImageIO (and
// the ~250 libraries it brings) and EGL/GL live in modules opened on first use
// (core/common/module_loader.h), so `--help` and `map` map neither, `texture --renderer cpu` maps
// the image module but no EGL, and a missing module is a clear error, not a crash. The dynamic
// loader itself reports what it loaded (LD_DEBUG=files), transitive and dlopen'ed libraries
// included. Speed is measured in bench/startup.sh, never asserted here.

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace {

namespace fs = std::filesystem;

std::string readText(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

struct TracedRun {
  int exit_code = -1;
  std::string stderr_text;
  std::vector<std::string> loaded;  // every file the dynamic loader loaded, as it names them

  bool loadedAny(const std::string& part) const {
    for (const std::string& f : loaded)
      if (f.find(part) != std::string::npos) return true;
    return false;
  }
  std::string loadedList() const {
    std::string s;
    for (const std::string& f : loaded) s += "  " + f + "\n";
    return s;
  }
};

/// `env flexistickers args` (env: shell assignments, "A=1 B=2") with LD_DEBUG=files; stdout discarded.
TracedRun runTraced(const fs::path& scratch, const std::string& args, const std::string& env = "") {
  const fs::path trace = scratch / "trace";
  fs::remove_all(trace);
  fs::create_directories(trace);
  const fs::path err = scratch / "stderr.txt";
  // Shell assignments in front of the command: only the executable runs with them, not the shell.
  const std::string cmd = env + " LD_DEBUG=files LD_DEBUG_OUTPUT='" + (trace / "ld").string() + "' " + FLEXI_CLI_PATH +
                          " " + args + " 2>'" + err.string() + "' >/dev/null";
  const int status = std::system(cmd.c_str());
  TracedRun r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.stderr_text = readText(err);
  for (const auto& e : fs::directory_iterator(trace)) {
    std::istringstream lines(readText(e.path()));
    for (std::string line; std::getline(lines, line);) {
      const size_t at = line.find("file=");
      if (at == std::string::npos) continue;
      const size_t end = line.find(" [", at);
      r.loaded.push_back(line.substr(at + 5, end == std::string::npos ? std::string::npos : end - at - 5));
    }
  }
  return r;
}

// Libraries that only the image module and the EGL backend bring (OpenImageIO's own plugins'
// dependencies among them): none may be mapped by a command that needs neither.
const char* const kImageLibraries[] = {"libflexi_image_oiio", "libOpenImageIO", "libopencv", "libavcodec", "libgdal",
                                       "libpoppler",          "libhdf5",        "libopenvdb"};
const char* const kEglLibraries[] = {"libflexi_render_egl", "libEGL", "libOpenGL", "libgbm"};
// What only the PostgreSQL store's module brings (libpq and its Kerberos, LDAP, GnuTLS, SASL).
const char* const kPostgresLibraries[] = {"libflexi_store_postgres", "libpq", "libgssapi_krb5", "libldap"};
// GLVND's GLX and dispatch libraries: OpenImageIO's OpenCV needs them too, so only a process with
// neither module is free of them.
const char* const kGlxLibraries[] = {"libGLX", "libGLdispatch"};

class Startup : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::temp_directory_path() / ("flexi_startup_" + std::to_string(::getpid())));
    fs::create_directories(*dir_);
    // The demo case (a 9408-face cylinder, its photo and constraints) for map and texture.
    const std::string cmd = std::string(FLEXI_CLI_PATH) + " demo --out '" + dir_->string() + "' >/dev/null 2>&1";
    demo_ok_ = std::system(cmd.c_str()) == 0;
  }
  static void TearDownTestSuite() {
    std::error_code ec;
    fs::remove_all(*dir_, ec);
    delete dir_;
  }
  void SetUp() override { ASSERT_TRUE(demo_ok_) << "flexistickers demo failed"; }

  static std::string path(const std::string& name) { return (*dir_ / name).string(); }
  static std::string texture(const std::string& renderer) {
    return "texture --mesh " + path("model.obj") + " --image " + path("photo.png") + " --constraints " +
           path("constraints.json") + " --atlas-size 256 --renderer " + renderer + " --out " + path("model.glb");
  }
  /// A directory holding only the modules named (symbolic links to the build's), for FLEXI_MODULE_DIR.
  static fs::path moduleDirWith(const std::string& name, const std::vector<std::string>& modules) {
    const fs::path d = *dir_ / name;
    fs::remove_all(d);
    fs::create_directories(d);
    for (const std::string& m : modules) fs::create_symlink(buildModule(m), d / m);
    return d;
  }
  static fs::path buildModule(const std::string& file) {
    return fs::path(FLEXI_BUILD_DIR) / "lib" / "flexistickers" / file;
  }

  static fs::path* dir_;
  static bool demo_ok_;
};
fs::path* Startup::dir_ = nullptr;
bool Startup::demo_ok_ = false;

TEST_F(Startup, HelpMapsNeitherOpenImageIONorEgl) {
  const TracedRun r = runTraced(*dir_, "--help");
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  // The trace works: the C++ runtime is in it.
  ASSERT_TRUE(r.loadedAny("libstdc++")) << r.loadedList();
  for (const char* lib : kImageLibraries)
    EXPECT_FALSE(r.loadedAny(lib)) << lib << " loaded by --help:\n" << r.loadedList();
  for (const char* lib : kEglLibraries)
    EXPECT_FALSE(r.loadedAny(lib)) << lib << " loaded by --help:\n" << r.loadedList();
  for (const char* lib : kGlxLibraries)
    EXPECT_FALSE(r.loadedAny(lib)) << lib << " loaded by --help:\n" << r.loadedList();
  for (const char* lib : kPostgresLibraries)
    EXPECT_FALSE(r.loadedAny(lib)) << lib << " loaded by --help:\n" << r.loadedList();
}

TEST_F(Startup, MapMapsNeitherOpenImageIONorEgl) {
  const TracedRun r = runTraced(*dir_, "map --quiet --mesh " + path("model.obj") + " --constraints " +
                                           path("constraints.json") + " --out " + path("mapping.json"));
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  ASSERT_TRUE(r.loadedAny("libstdc++")) << r.loadedList();
  for (const char* lib : kImageLibraries)
    EXPECT_FALSE(r.loadedAny(lib)) << lib << " loaded by map:\n" << r.loadedList();
  for (const char* lib : kEglLibraries) EXPECT_FALSE(r.loadedAny(lib)) << lib << " loaded by map:\n" << r.loadedList();
  for (const char* lib : kGlxLibraries) EXPECT_FALSE(r.loadedAny(lib)) << lib << " loaded by map:\n" << r.loadedList();
  for (const char* lib : kPostgresLibraries)
    EXPECT_FALSE(r.loadedAny(lib)) << lib << " loaded by map:\n" << r.loadedList();
}

TEST_F(Startup, TextureOnTheCpuBackendLoadsTheImageModuleAndNoEgl) {
  const TracedRun r = runTraced(*dir_, texture("cpu"));
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("renderer: cpu"), std::string::npos) << r.stderr_text;
  // The module of this build tree, next to the executable, and OpenImageIO through it.
  EXPECT_TRUE(r.loadedAny(fs::weakly_canonical(buildModule("libflexi_image_oiio.so")).string())) << r.loadedList();
  EXPECT_TRUE(r.loadedAny("libOpenImageIO")) << r.loadedList();
  for (const char* lib : kEglLibraries)
    EXPECT_FALSE(r.loadedAny(lib)) << lib << " loaded by the CPU backend:\n" << r.loadedList();
}

TEST_F(Startup, WithoutTheImageModuleImageCommandsFailClearlyAndMapStillWorks) {
  const fs::path empty = moduleDirWith("no_modules", {});
  const std::string env = "FLEXI_MODULE_DIR='" + empty.string() + "'";
  const TracedRun t = runTraced(*dir_, texture("cpu"), env);
  EXPECT_EQ(t.exit_code, 1) << t.stderr_text;
  // One line: what is missing and where it was looked for.
  EXPECT_EQ(t.stderr_text.rfind("flexistickers: error: ", 0), 0u) << t.stderr_text;
  EXPECT_NE(t.stderr_text.find("no image support: libflexi_image_oiio.so not found (looked in " + empty.string()),
            std::string::npos)
      << t.stderr_text;
  EXPECT_EQ(t.stderr_text.find('\n'), t.stderr_text.size() - 1) << t.stderr_text;
  const TracedRun m = runTraced(*dir_,
                                "map --quiet --mesh " + path("model.obj") + " --constraints " +
                                    path("constraints.json") + " --out " + path("mapping2.json"),
                                env);
  EXPECT_EQ(m.exit_code, 0) << m.stderr_text;
}

// --store postgresql://... opens the PostgreSQL module (and libpq) on demand: without the module
// serve refuses to start with one line saying so (no password echoed), and nothing else needs it.
TEST_F(Startup, WithoutThePostgresModuleServeOnPostgresFailsClearly) {
  const fs::path empty = moduleDirWith("no_postgres", {"libflexi_image_oiio.so"});
  const std::string env = "FLEXI_MODULE_DIR='" + empty.string() + "'";
  const TracedRun r = runTraced(
      *dir_, "serve --port 0 --no-demo --store postgresql://flexi:s3cret@127.0.0.1:1/flexi --data " + path("pgdata"), env);
  EXPECT_NE(r.exit_code, 0) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("no PostgreSQL support: libflexi_store_postgres.so not found"), std::string::npos)
      << r.stderr_text;
  EXPECT_EQ(r.stderr_text.find("s3cret"), std::string::npos) << "the password was printed: " << r.stderr_text;
  for (const char* lib : {"libpq", "libgssapi_krb5"}) EXPECT_FALSE(r.loadedAny(lib)) << lib << "\n" << r.loadedList();
}

TEST_F(Startup, WithoutTheEglModuleAutoPaintsOnTheCpuAndEglSaysWhy) {
  if (!fs::exists(buildModule("libflexi_render_egl.so"))) GTEST_SKIP() << "this build has no EGL backend";
  const fs::path images_only = moduleDirWith("images_only", {"libflexi_image_oiio.so"});
  const std::string env = "FLEXI_MODULE_DIR='" + images_only.string() + "'";
  const TracedRun automatic = runTraced(*dir_, texture("auto"), env);
  ASSERT_EQ(automatic.exit_code, 0) << automatic.stderr_text;
  EXPECT_NE(automatic.stderr_text.find("renderer: cpu -- auto: no EGL backend: libflexi_render_egl.so not found"),
            std::string::npos)
      << automatic.stderr_text;
  for (const char* lib : kEglLibraries) EXPECT_FALSE(automatic.loadedAny(lib)) << lib << "\n" << automatic.loadedList();
  const TracedRun egl = runTraced(*dir_, texture("egl"), env);
  EXPECT_EQ(egl.exit_code, 1) << egl.stderr_text;
  EXPECT_NE(egl.stderr_text.find("--renderer egl: no EGL backend: libflexi_render_egl.so not found"), std::string::npos)
      << egl.stderr_text;
}

TEST_F(Startup, AutoOpensTheEglModuleOfThisBuild) {
  // Whether a context can then be made depends on the machine (a GPU, Mesa's llvmpipe, or
  // nothing): auto paints either way, and the backend library of this build tree was opened.
  if (!fs::exists(buildModule("libflexi_render_egl.so"))) GTEST_SKIP() << "this build has no EGL backend";
  const TracedRun r = runTraced(*dir_, texture("auto"));
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  EXPECT_TRUE(r.loadedAny(fs::weakly_canonical(buildModule("libflexi_render_egl.so")).string())) << r.loadedList();
}

}  // namespace
